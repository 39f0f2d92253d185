"""Multi-view feature tracks: the connected components of the pairwise match graph."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


@dataclass
class Tracks:
    """Observations [M] grouped into tracks 0..num_tracks-1, sorted by track."""

    frame: np.ndarray  # [M] int64 capture frame index
    keypoint: np.ndarray  # [M] int64 keypoint index within that frame
    track: np.ndarray  # [M] int64 track id
    num_tracks: int

    def subset(self, keep_obs: np.ndarray) -> tuple[Tracks, np.ndarray]:
        """The observations where ``keep_obs`` [M] is true, tracks left with fewer than
        two observations dropped and the rest renumbered in order; also returns the old
        ids [T'] of the surviving tracks (new id k was old id ``kept[k]``)."""
        frame, keypoint, track = self.frame[keep_obs], self.keypoint[keep_obs], self.track[keep_obs]
        counts = np.bincount(track, minlength=self.num_tracks)
        alive = counts[track] >= 2
        kept, new_ids = np.unique(track[alive], return_inverse=True)
        return Tracks(frame[alive], keypoint[alive], new_ids.astype(np.int64), len(kept)), kept


def build_tracks(num_keypoints: dict[int, int], matches: dict[tuple[int, int], np.ndarray]) -> Tracks:
    """Tracks from matches (i, j) -> [K, 2] keypoint indices; frames are the keys of
    ``num_keypoints`` (frame -> its keypoint count).

    A component that holds two keypoints of one frame is a chain of mismatches, not one
    3D point, and is dropped whole.
    """
    frames = sorted(num_keypoints)
    offset = dict(zip(frames, np.cumsum([0] + [num_keypoints[f] for f in frames[:-1]])))
    n_nodes = int(sum(num_keypoints.values()))
    pairs = [(p, m) for p, m in matches.items() if p[0] in offset and p[1] in offset and len(m)]
    if not pairs:
        return _empty()
    a = np.concatenate([offset[i] + m[:, 0] for (i, _), m in pairs])
    b = np.concatenate([offset[j] + m[:, 1] for (_, j), m in pairs])
    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n_nodes, n_nodes))
    _, labels = connected_components(graph, directed=False)
    node_frame = np.repeat(frames, [num_keypoints[f] for f in frames])
    node_kp = np.concatenate([np.arange(num_keypoints[f]) for f in frames])
    matched = np.zeros(n_nodes, dtype=bool)
    matched[a] = matched[b] = True
    nodes = np.flatnonzero(matched)
    labels = labels[nodes]
    # A component is consistent when its observations' frames are all distinct.
    n_obs = np.bincount(labels)
    n_frames = np.bincount(np.unique(np.stack([labels, node_frame[nodes]]), axis=1)[0], minlength=len(n_obs))
    good = (n_obs == n_frames)[labels]
    nodes, labels = nodes[good], labels[good]
    order = np.argsort(labels, kind="stable")
    nodes, labels = nodes[order], labels[order]
    _, track = np.unique(labels, return_inverse=True)
    return Tracks(node_frame[nodes].astype(np.int64), node_kp[nodes].astype(np.int64), track.astype(np.int64),
                  int(track.max()) + 1 if len(track) else 0)


def _empty() -> Tracks:
    none = np.zeros(0, dtype=np.int64)
    return Tracks(none, none.copy(), none.copy(), 0)
