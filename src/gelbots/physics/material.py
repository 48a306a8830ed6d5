"""Material parameters of a gel: the validated, frozen parameter set every model uses.

Units: c0 is the dimensionless cross-link (elastic strand) density c0 v0 (report: "c0");
lengths in Kuhn lengths b; the loop parameters gamma0/b and kappa = k_f0/(k_r0 b^3) are
dimensionless (report eqs. 1-6, docs/model.md §6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from gelbots.errors import require, require_choice

StrandModel = Literal["shared-end-to-end", "report-literal"]
DensityModel = Literal["saddle", "exact"]
ClosureModel = Literal["gaussian", "exact"]

STRAND_MODELS = ("shared-end-to-end", "report-literal")
DENSITY_MODELS = ("saddle", "exact")
CLOSURE_MODELS = ("gaussian", "exact")


@dataclass(frozen=True)
class GelMaterial:
    """Parameters of one gel material (validated on construction).

    Parameters
    ----------
    phi0 : float
        Polymer volume fraction in the as-prepared (reference) state, 0 < phi0 < 1.
    c0 : float
        Elastic strand density c0 v0 (dimensionless), > 0.
    n : float
        Kuhn segments of the load-bearing part of a folded strand, > 0. ``math.inf`` gives
        Gaussian (neo-Hookean) strands: zeta = 1 (report eq. 9).
    l : float
        Kuhn segments hidden in each loop, >= 0; 0 means no loops (report eq. 10 only).
    loop_fraction : float
        f_L, fraction of strands that carry a loop, in [0, 1] (docs/model.md §6.1).
    n_plain : float or None
        Segments of the strands without loops; None means n + l (same backbone, no stickers).
    strand_model : {"shared-end-to-end", "report-literal"}
        How an unfolded strand is stretched (docs/model.md §6.8): variant B (default) or variant A.
    gamma_over_b : float
        Bell sensitivity gamma0/b of the loop-closing bond, > 0 (report eq. 2).
    kappa : float
        Closure/rupture ratio k_f0/(k_r0 b^3), > 0 (report eq. 6).
    density_model : {"saddle", "exact"}
        End-to-end density: report eq. 5 (saddle point) or the exact FJC (Treloar) sum.
    closure_model : {"gaussian", "exact"}
        Loop-closure density P_l(0): Gaussian limit (default) or exact FJC.
    chi1 : float
        Concentration coefficient of the Flory-Huggins chi (docs/model.md eq. 3.1).
    """

    phi0: float = 0.1
    c0: float = 1e-3
    n: float = 4.0
    l: float = 0.0
    loop_fraction: float = 1.0
    n_plain: float | None = None
    strand_model: StrandModel = "shared-end-to-end"
    gamma_over_b: float = 1.0
    kappa: float = 1e4
    density_model: DensityModel = "saddle"
    closure_model: ClosureModel = "gaussian"
    chi1: float = 0.518

    def __post_init__(self) -> None:
        require(0.0 < self.phi0 < 1.0, "phi0", self.phi0, "must be in (0, 1)")
        require(self.c0 > 0.0 and math.isfinite(self.c0), "c0", self.c0, "must be > 0")
        require(self.n > 0.0, "n", self.n, "must be > 0 (math.inf for neo-Hookean strands)")
        require(self.l >= 0.0 and math.isfinite(self.l), "l", self.l, "must be >= 0")
        require(
            0.0 <= self.loop_fraction <= 1.0,
            "loop_fraction",
            self.loop_fraction,
            "must be in [0, 1]",
        )
        if self.n_plain is not None:
            require(self.n_plain > 0.0, "n_plain", self.n_plain, "must be > 0")
        require(self.gamma_over_b > 0.0, "gamma_over_b", self.gamma_over_b, "must be > 0")
        require(self.kappa > 0.0, "kappa", self.kappa, "must be > 0")
        require(math.isfinite(self.chi1), "chi1", self.chi1, "must be finite")
        require_choice("strand_model", self.strand_model, STRAND_MODELS)
        require_choice("density_model", self.density_model, DENSITY_MODELS)
        require_choice("closure_model", self.closure_model, CLOSURE_MODELS)
        if self.l > 0:
            require(
                math.isfinite(self.n), "n", self.n, "must be finite when l > 0 (loops need FJC)"
            )

    @property
    def has_loops(self) -> bool:
        """True when strands carry loops (l > 0 and f_L > 0)."""
        return self.l > 0 and self.loop_fraction > 0

    @property
    def plain_segments(self) -> float:
        """Segments of the loop-free strands: n_plain, or n + l when not given."""
        return self.n + self.l if self.n_plain is None else self.n_plain

    def with_(self, **changes) -> GelMaterial:
        """A copy with some parameters changed (validated again)."""
        return replace(self, **changes)
