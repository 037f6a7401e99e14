"""Phase-filtered similarity between data edges and model walkers (paper §V, eq. 8).

For frame k and model pose p,

    s(k, p) = (1 / N_k) Σ_{x ∈ E_k} Γ_p(x − t) · [ |Φ_k(x) − Φ_p(x − t)|_π ≤ δΦ ]  −  c(k, p),

maximised over small translations t of the model walker (a search the paper leaves implicit:
it absorbs errors of the projected torso centre). E_k are the data edge pixels in the walker's
region (N_k of them), Φ_k the data phase, Γ_p and Φ_p the model's distance and phase maps,
|·|_π the orientation difference modulo π. Dividing by N_k makes s the fraction of the frame's
edge evidence that the pose explains; it is comparable across poses within a frame (which is
all argmax_p needs) and roughly across frames (used as a confidence).

c(k, p) is our clutter correction (config `clutter_correction`): what a frame whose N_k edges
fell at random in its region R_k would score, (1/|R_k|) Σ_{x∈R_k} Γ_p(x) · 2δΦ/π. Without it, poses
with long contours (legs apart) sweep more clutter and are preferred whatever the frame shows.

Implementation: the phase filter is folded into a look-up table. Data orientations are
quantised into K bins; for each bin b the table holds Γ_p(x) · [|θ_b − Φ_p(x)|_π ≤ δΦ] for every
pixel and pose, a (K·H·W, P) matrix. A frame's score for every pose is then the sum of the
table rows its edge pixels index, and a translation only shifts the indices: cost
O(edges × shifts × P) gathers, batched over frames, no dense frames × poses × pixels product.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch


def phase_table(gamma: torch.Tensor, phi_model: torch.Tensor, bins: int, delta_phi_rad: float) -> torch.Tensor:
    """The phase-filtered distance-map table, (K·H·W, P) float32.

    Row b·H·W + y·W + x, column p holds Γ_p(y, x) if the centre of orientation bin b,
    θ_b = (b + ½)·π/K, lies within δΦ of Φ_p(y, x) modulo π, else 0.

    Args:
        gamma: (P, H, W) Γ_M.
        phi_model: (P, H, W) Φ_M in [0, π).
        bins: K.
        delta_phi_rad: δΦ, radians.
    """
    if gamma.shape != phi_model.shape or gamma.ndim != 3:
        raise ValueError(f"gamma {tuple(gamma.shape)} and phi {tuple(phi_model.shape)} must both be (P, H, W)")
    p, h, w = gamma.shape
    phi = phi_model.float().permute(1, 2, 0)  # (H, W, P): the table's row-major layout
    g = gamma.float().permute(1, 2, 0)
    zero = torch.zeros((), device=gamma.device)
    out = torch.empty((bins, h, w, p), device=gamma.device)
    for b in range(bins):
        diff = torch.remainder((b + 0.5) * (math.pi / bins) - phi, math.pi)
        out[b] = torch.where(torch.minimum(diff, math.pi - diff) <= delta_phi_rad, g, zero)
    return out.reshape(bins * h * w, p)


def orientation_bins(phi: torch.Tensor, bins: int) -> torch.Tensor:
    """Bin index (int64) of orientations in [0, π)."""
    return torch.clamp((phi * (bins / math.pi)).long(), 0, bins - 1)


def search_shifts(radius: int) -> list[tuple[int, int]]:
    """Integer translations (dx, dy) within a disc of `radius` pixels, (0, 0) first."""
    out = [(0, 0)]
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if (dx, dy) != (0, 0) and dx * dx + dy * dy <= radius * radius + 0.5:
                out.append((dx, dy))
    return out


def chance_similarity(region: torch.Tensor, gamma: torch.Tensor, delta_phi_rad: float) -> torch.Tensor:
    """c(k, p): the similarity of edges spread at random over each frame's region.

    Args:
        region: (N, H, W) bool.
        gamma: (P, H, W) Γ_M.

    Returns:
        (N, P) float32.
    """
    r = region.reshape(region.shape[0], -1).float()
    mass = r @ gamma.reshape(gamma.shape[0], -1).float().T
    area = r.sum(dim=1, keepdim=True).clamp(min=1.0)
    return mass / area * (2.0 * delta_phi_rad / math.pi)


@dataclass(frozen=True)
class SimilarityBatch:
    """Similarity of a batch of frames against all P poses.

    Attributes:
        s: (N, P) float32, eq. 8 at the best translation of each pose.
        shift: (N, P, 2) int64, that translation (dx, dy) of the model walker, canonical px.
        edge_count: (N,) int64, data edge pixels N_k.
    """

    s: torch.Tensor
    shift: torch.Tensor
    edge_count: torch.Tensor


def _shifted_scores(
    frame_of: torch.Tensor,
    y: torch.Tensor,
    x: torch.Tensor,
    b: torch.Tensor,
    offsets: list[tuple[torch.Tensor, torch.Tensor]],
    n: int,
    h: int,
    w: int,
    table: torch.Tensor,
) -> torch.Tensor:
    """Σ over each frame's edges of table rows, for several translations: (S, N, P).

    `offsets[s]` = (dx, dy), per edge (E,) or broadcastable, of translation s. One sparse
    (S·N × K·H·W) incidence matrix times the table: rows ordered shift-major, frame-minor,
    which `nonzero`'s frame-sorted edges already give, so the CSR needs no sort.
    """
    rows, cols, vals = [], [], []
    for si, (dx, dy) in enumerate(offsets):
        # A model displaced by (dx, dy) is compared at x − (dx, dy).
        yy, xx = y - dy, x - dx
        ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
        rows.append(frame_of + si * n)
        cols.append(b * (h * w) + yy.clamp(0, h - 1) * w + xx.clamp(0, w - 1))
        vals.append(ok.to(table.dtype))
    count = len(offsets) * n
    r = torch.cat(rows)
    crow = torch.zeros(count + 1, dtype=torch.int64, device=table.device)
    crow[1:] = torch.cumsum(torch.bincount(r, minlength=count), 0)
    with warnings.catch_warnings():  # "sparse CSR is beta" / "invariant checks disabled": known, harmless here
        warnings.simplefilter("ignore", UserWarning)
        a = torch.sparse_csr_tensor(crow, torch.cat(cols), torch.cat(vals), (count, table.shape[0]),
                                    device=table.device)
        return (a @ table).view(len(offsets), n, table.shape[1])


def similarity(
    edges: torch.Tensor,
    phi_data: torch.Tensor,
    table: torch.Tensor,
    bins: int,
    shifts: list[tuple[int, int]],
    chance: torch.Tensor | None = None,
    coarse_poses: int = 8,
) -> SimilarityBatch:
    """Eq. 8 for frames × poses × translations.

    With more than 9 translations the search is two-stage: all translations against every
    (P / coarse_poses)-th pose give each frame's best translation, then its 3×3 neighbourhood is
    searched against all poses (the walker's position does not depend much on its pose; the
    cost drops from |shifts|·P to |shifts|·coarse_poses + 9·P table rows per edge pixel).

    Args:
        edges: (N, H, W) bool data edges.
        phi_data: (N, H, W) data phase Φ_D in [0, π).
        table: (K·H·W, P) from `phase_table` (same H, W).
        bins: K.
        shifts: translations (dx, dy) of the model walker, canonical px.
        chance: optional (N, P) clutter term subtracted from s.
        coarse_poses: poses in the first stage of the translation search.
    """
    n, h, w = edges.shape
    p = table.shape[1]
    if table.shape[0] != bins * h * w:
        raise ValueError(f"table has {table.shape[0]} rows; expected K·H·W = {bins * h * w}")
    idx = edges.nonzero(as_tuple=False)  # (E, 3): frame, y, x; sorted by frame
    frame_of, y, x = idx[:, 0], idx[:, 1], idx[:, 2]
    b = orientation_bins(phi_data[frame_of, y, x], bins)
    count = torch.bincount(frame_of, minlength=n)
    denom = count.clamp(min=1).to(table.dtype)[None, :, None]
    dev = table.device
    if len(shifts) > 9:
        step = max(p // max(int(coarse_poses), 1), 1)
        coarse = table[:, ::step].contiguous()
        offs = [(torch.tensor(dx, device=dev), torch.tensor(dy, device=dev)) for dx, dy in shifts]
        sc = _shifted_scores(frame_of, y, x, b, offs, n, h, w, coarse)  # (S, N, Pc)
        if chance is not None:
            sc = sc / denom - chance[None, :, ::step]
        centre = torch.tensor(shifts, device=dev)[sc.amax(dim=2).argmax(dim=0)]  # (N, 2)
        fine = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    else:
        centre = torch.zeros((n, 2), dtype=torch.long, device=dev)
        fine = list(shifts)
    cx, cy = centre[frame_of, 0], centre[frame_of, 1]
    offs = [(cx + dx, cy + dy) for dx, dy in fine]
    sf = _shifted_scores(frame_of, y, x, b, offs, n, h, w, table) / denom  # (S', N, P)
    best, which = sf.max(dim=0)
    delta = torch.tensor(fine, device=dev)[which]  # (N, P, 2)
    shift = centre[:, None, :] + delta
    if chance is not None:
        best = best - chance
    best = torch.where(count[:, None] > 0, best, torch.zeros_like(best))
    return SimilarityBatch(best, shift, count)


__all__ = [
    "SimilarityBatch",
    "chance_similarity",
    "orientation_bins",
    "phase_table",
    "search_shifts",
    "similarity",
]
