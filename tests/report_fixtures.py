"""Hand-made run folders for report tests: a sweep index and results files with known numbers."""

from __future__ import annotations

import json
from pathlib import Path

from lhgs.run.rundir import RunDir

# (label, scene) -> (run_id, psnr, psnr_ttr, ssim_ttr, train_s)
RUNS = {
    ("3dgs", "bedroom"): ("r1", 27.0, 29.0, 0.90, 100.0),
    ("3dgs", "studio"): ("r2", 25.0, 27.5, 0.85, 80.0),
    ("lighthousegs", "bedroom"): ("r3", 29.0, 32.0, 0.95, 110.0),
    ("lighthousegs", "studio"): ("r4", 26.0, 29.5, 0.91, 90.0),
}


def make_sweep(root: Path, prior_sources: dict[str, dict] | None = None) -> Path:
    """Four finished runs, a row reusing r2 on studio, and a row whose run never finished;
    ``prior_sources``: scene -> the sources its runs record."""
    rows = []
    for i, ((label, scene), (rid, psnr, psnr_ttr, ssim_ttr, train_s)) in enumerate(RUNS.items()):
        folder = root / "runs" / scene / rid
        run = RunDir.create(folder)
        for t, value in ((train_s / 2, psnr - 3), (train_s, psnr)):
            run.curve_row({"train_s": t, "step": int(t), "n_gaussians": 1000, "psnr": value, "ssim": 0.5})
        run.write_results({"ids": {"run_id": rid, "method": label, "scene": scene, "seed": 0},
                           "psnr": psnr, "psnr_ttr": psnr_ttr, "ssim": ssim_ttr - 0.02, "ssim_ttr": ssim_ttr,
                           "lpips": None, "lpips_ttr": None, "n_gaussians": 1000, "train_s": train_s,
                           "prior_sources": (prior_sources or {}).get(scene, {})})
        run.mark_complete()
        rows.append({"row": i % 2, "label": label, "scene": scene, "seed": 0, "run_id": rid, "source_run_id": rid,
                     "action": "launch", "reasons": [], "folder": str(folder)})
    rows.append({"row": 2, "label": "3dgs + tone", "scene": "studio", "seed": 0, "run_id": "r5",
                 "source_run_id": "r2", "action": "reuse", "reasons": ["tone affine: no exposure change"],
                 "folder": str(root / "runs" / "studio" / "r5")})
    rows.append({"row": 2, "label": "3dgs + tone", "scene": "bedroom", "seed": 0, "run_id": "r6",
                 "source_run_id": "r6", "action": "launch", "reasons": [],
                 "folder": str(root / "runs" / "bedroom" / "r6")})
    (root / "sweep.json").write_text(json.dumps({"study": "demo", "rows": rows, "paper": None}))
    return root


# (label, scene) -> psnr_ttr of seeds 0, 1, 2. bedroom: lighthousegs leads scaffold_gs leads 3dgs
# on every seed (best and second); studio: lighthousegs and 3dgs swap places from seed to seed
# (tied), both clear of scaffold_gs; mean column: lighthousegs's lead is real, 3dgs over
# scaffold_gs is not (no second).
SEEDED = {
    ("3dgs", "bedroom"): (29.0, 29.3, 28.8),
    ("3dgs", "studio"): (29.6, 29.2, 29.5),
    ("lighthousegs", "bedroom"): (32.0, 32.2, 31.9),
    ("lighthousegs", "studio"): (29.5, 29.8, 29.4),
    ("scaffold_gs", "bedroom"): (30.0, 30.4, 29.9),
    ("scaffold_gs", "studio"): (28.0, 28.3, 27.9),
}


def make_seeded_sweep(root: Path) -> Path:
    """Three labels by two scenes by three seeds, every run finished; PSNR before refinement is
    2.5 dB under ``SEEDED``, SSIM and LPIPS follow it (LPIPS lower where PSNR is higher)."""
    rows = []
    for i, ((label, scene), values) in enumerate(SEEDED.items()):
        for seed, psnr_ttr in enumerate(values):
            rid = f"{label}-{scene}-{seed}"
            folder = root / "runs" / scene / rid
            run = RunDir.create(folder)
            run.write_results({"ids": {"run_id": rid, "method": label, "scene": scene, "seed": seed},
                               "psnr": psnr_ttr - 2.5, "psnr_ttr": psnr_ttr, "ssim": round(psnr_ttr / 36, 3),
                               "ssim_ttr": round(psnr_ttr / 35, 3), "lpips": round(0.55 - psnr_ttr / 100, 3),
                               "lpips_ttr": round(0.5 - psnr_ttr / 100, 3), "n_gaussians": 1000,
                               "train_s": 60.0 + seed})
            run.mark_complete()
            rows.append({"row": i // 2, "label": label, "scene": scene, "seed": seed, "run_id": rid,
                         "source_run_id": rid, "action": "launch", "reasons": [], "folder": str(folder)})
    (root / "sweep.json").write_text(json.dumps({"study": "seeded", "rows": rows, "paper": None}))
    return root
