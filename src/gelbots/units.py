"""The model's units in physical units (docs/model.md §1), defined once for the package.

Inside the package lengths are in undeformed element edges Δ0 and times in τ0 = Δ0²/(Λ0 kT/v0);
these constants convert them for reports, series files and figures.
"""

from __future__ import annotations

#: τ0 in seconds: τ0 = D′Δ0²/D_phys with Δ0 = 40 µm, D′ = 0.14, D_phys = 2e-7 cm²/s (≈ 11 s).
TAU0_SECONDS = 11.0
#: Δ0 in µm (the report's undeformed element edge).
MICRONS_PER_UNIT = 40.0

__all__ = ["MICRONS_PER_UNIT", "TAU0_SECONDS"]
