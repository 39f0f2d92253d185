"""Summary of a renderer benchmark run: one Markdown table, derived figures and target checks.

Every figure in it comes from the same pytest session, so ratios compare timings taken
under the same machine load.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# Estimated float operations per (Gaussian, pixel) evaluation of the kernel, counted from
# csrc/raster_*.cpp: sigma 10, exp 17, compositing 4 + 2 per channel (forward); the
# backward replays the forward (31) and adds about 30 + 6 per channel of gradient terms.
FORWARD_FLOPS_PER_EVAL = 31
BACKWARD_FLOPS_PER_EVAL = 61
FLOPS_PER_CHANNEL = (2, 8)  # forward, backward
N_CHANNELS = 3

# The targets (full forward+backward, room and uniform scenes, 50k Gaussians, 160x120).
TARGET_LABELS = ("room-50k-160x120", "uniform-50k-160x120")
TARGET_MS = 40.0
TARGET_PEER_RATIO = 30.0


@dataclass
class RenderReport:
    seconds: dict[tuple[str, str, str], float] = field(default_factory=dict)  # (label, stage, impl) -> best round
    evaluations: dict[str, int] = field(default_factory=dict)  # label -> reference-traversal pairs
    peak_flops: float | None = None
    load_average: tuple[float, float, float] | None = None

    def add(self, label: str, stage: str, impl: str, median_s: float) -> None:
        self.seconds[(label, stage, impl)] = median_s

    def _ms(self, label: str, stage: str, impl: str) -> float | None:
        s = self.seconds.get((label, stage, impl))
        return None if s is None else 1e3 * s

    def _ratio(self, label: str, stage: str, peer: str) -> float | None:
        ours, theirs = self.seconds.get((label, stage, "cpu")), self.seconds.get((label, stage, peer))
        return None if ours is None or theirs is None else theirs / ours

    def _peak_fraction(self, label: str) -> float | None:
        fwd = self.seconds.get((label, "raster_fwd_bwd", "cpu"))
        if fwd is None or not self.peak_flops or label not in self.evaluations:
            return None
        flops = FORWARD_FLOPS_PER_EVAL + BACKWARD_FLOPS_PER_EVAL + sum(FLOPS_PER_CHANNEL) * N_CHANNELS
        return self.evaluations[label] * flops / fwd / self.peak_flops

    def markdown(self) -> str:
        labels = sorted({k[0] for k in self.seconds}, key=_label_order)
        head = ("| workload | raster fwd ms | raster fwd+bwd ms | full fwd ms | full fwd+bwd ms | proj fwd+bwd ms | "
                "ref. evals | G evals/s (fwd) | x twin (raster fwd+bwd) | x twin (proj fwd+bwd) | "
                "x peer (full fwd+bwd) | % fp32 peak (raster fwd+bwd) |")
        lines = [head, "|" + "---|" * (head.count("|") - 1)]
        for label in labels:
            fwd = self.seconds.get((label, "raster_fwd", "cpu"))
            rate = self.evaluations.get(label, 0) / fwd / 1e9 if fwd else None
            frac = self._peak_fraction(label)
            cells = [
                label, _fmt(self._ms(label, "raster_fwd", "cpu")), _fmt(self._ms(label, "raster_fwd_bwd", "cpu")),
                _fmt(self._ms(label, "full_fwd", "cpu")), _fmt(self._ms(label, "full_fwd_bwd", "cpu")),
                _fmt(self._ms(label, "projection_fwd_bwd", "cpu"), 2),
                f"{self.evaluations.get(label, 0):,}", _fmt(rate, 2),
                _fmt(self._ratio(label, "raster_fwd_bwd", "twin")),
                _fmt(self._ratio(label, "projection_fwd_bwd", "twin")),
                _fmt(self._ratio(label, "full_fwd_bwd", "peer")),
                _fmt(None if frac is None else 100 * frac, 1),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines.append("times: best of the rounds (ms); ratios: peer time / our time, same stage, same run")
        if self.peak_flops:
            lines.append(f"fp32 peak (2048^3 matmul, same run): {self.peak_flops / 1e9:.1f} GFLOP/s")
        if self.load_average:
            lines.append("load average at the end of the run (1, 5, 15 min): "
                         + ", ".join(f"{x:.2f}" for x in self.load_average))
        lines.append("")
        lines.extend(self.target_lines())
        return "\n".join(lines) + "\n"

    def target_lines(self) -> list[str]:
        out = []
        for label in TARGET_LABELS:
            ms = self._ms(label, "full_fwd_bwd", "cpu")
            ratio = self._ratio(label, "full_fwd_bwd", "peer")
            if ms is not None:
                verdict = "met" if ms <= TARGET_MS else "MISSED"
                out.append(f"target {label} full fwd+bwd <= {TARGET_MS:.0f} ms: {ms:.1f} ms, {verdict}")
            if ratio is not None:
                verdict = "met" if ratio >= TARGET_PEER_RATIO else "MISSED"
                out.append(f"target {label} >= {TARGET_PEER_RATIO:.0f}x peer (b): {ratio:.1f}x, {verdict}")
        return out


def _fmt(x: float | None, digits: int = 1) -> str:
    return "skipped" if x is None else f"{x:.{digits}f}"


def _label_order(label: str) -> tuple:
    dist, n, res = label.split("-")
    w, h = res.split("x")
    return dist, int(n.rstrip("k")), int(w)
