"""Published Santa Barbara cluster values to compare with (theory.md §10).

Each entry: source, scheme, quantity, value (with low/high where a range is quoted),
unit, redshift and a confidence note carried over from theory.md ([seed], [recalled],
[derived]).  Our initial conditions are a new realisation with the same statistics,
so only these statistics can be compared, not the merger history.
"""

from __future__ import annotations

REFERENCE_VALUES: tuple[dict, ...] = (
    dict(source="Saitoh & Makino 2016", scheme="mean of DISPH/SSPH runs", quantity="r200", value=2900.0,
         low=None, high=None, unit="kpc", redshift=0.0, note="[seed] R200 ~ 2.9 Mpc"),
    dict(source="Saitoh & Makino 2016", scheme="mean of DISPH/SSPH runs", quantity="m200", value=1.4e15,
         low=None, high=None, unit="Msun", redshift=0.0, note="[seed] 16% above Heitmann et al. 2005"),
    dict(source="Saitoh & Makino 2016", scheme="DISPH", quantity="gas_fraction", value=0.0975,
         low=0.097, high=0.098, unit="", redshift=0.0, note="[seed] inside R200"),
    dict(source="Saitoh & Makino 2016", scheme="SSPH", quantity="gas_fraction", value=0.0935,
         low=0.093, high=0.094, unit="", redshift=0.0, note="[seed] inside R200"),
    dict(source="Saitoh & Makino 2016", scheme="DISPH", quantity="core_radius", value=150.0,
         low=None, high=None, unit="kpc", redshift=0.0, note="[seed] Eq. C1, insensitive to resolution"),
    dict(source="Saitoh & Makino 2016", scheme="DISPH", quantity="core_entropy", value=-4.0,
         low=None, high=None, unit="", redshift=0.0, note="[seed] little or no gas below s = -4"),
    dict(source="Saitoh & Makino 2016", scheme="SSPH (high resolution)", quantity="core_radius", value=None,
         low=None, high=None, unit="kpc", redshift=0.0, note="[seed] cuspy: the core nearly vanishes by z = 0"),
    dict(source="Saitoh & Makino 2016", scheme="DISPH", quantity="core_radius", value=100.0,
         low=None, high=None, unit="kpc", redshift=0.5, note="[seed] ~20 kpc at z ~ 3 growing to ~100 kpc"),
    dict(source="Saitoh & Makino 2016", scheme="DISPH", quantity="core_entropy", value=-4.0,
         low=None, high=None, unit="", redshift=0.5, note="[seed] -7 at z ~ 3 rising to ~ -4"),
    dict(source="Frenk et al. 1999", scheme="code average", quantity="r200", value=2700.0,
         low=None, high=None, unit="kpc", redshift=0.0, note="[recalled]"),
    dict(source="Frenk et al. 1999", scheme="code average", quantity="m200", value=1.1e15,
         low=None, high=None, unit="Msun", redshift=0.0, note="[recalled]"),
    dict(source="Frenk et al. 1999", scheme="SPH codes", quantity="gas_fraction", value=0.09,
         low=None, high=None, unit="", redshift=0.0, note="[seed's summary]"),
    dict(source="Frenk et al. 1999", scheme="mesh codes", quantity="gas_fraction", value=0.1,
         low=None, high=None, unit="", redshift=0.0, note="[seed's summary]"),
    dict(source="Frenk et al. 1999 / Eulerian mesh codes", scheme="mesh", quantity="core_entropy", value=-3.0,
         low=-4.0, high=-2.0, unit="", redshift=0.0, note="[seed] about one unit above DISPH; treat as +-1"),
    dict(source="Heitmann et al. 2005", scheme="DM only, periodic", quantity="m200", value=1.2e15,
         low=None, high=None, unit="Msun", redshift=0.0, note="[derived from the seed's 16% statement]"),
)


def reference_for(quantity: str, redshift: float = 0.0) -> list[dict]:
    """Reference entries for one quantity at (about) ``redshift``."""
    return [r for r in REFERENCE_VALUES if r["quantity"] == quantity and abs(r["redshift"] - redshift) < 0.05]
