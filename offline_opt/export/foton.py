"""The LIGO foton filter file of a design: one module per filter, one SOS stage each.

Header lines ``# MODULES NAME ...`` and ``# SAMPLING RATE fs``; per module a ``# DESIGN`` line with the
zpk (Hz, foton's sign convention: roots given as their negatives) and a data line
``NAME idx 21 nSOS 0 0 label gain a1 a2 b1 b2 [...]``, the filter being
H(z) = gain * prod (1 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).
"""
from __future__ import annotations

import numpy as np


def foton_text(doc: dict, prefix: str = "ETISO") -> str:
    """LIGO foton filter file: one module per filter, one SOS stage each.

    Data lines hold ``gain a1 a2 b1 b2`` per section, with
    H(z) = gain * prod (1 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).
    """
    records = dict(doc["filters"])
    # the calibration filters (an instrument chain's), as modules of their own: CAL_X_DISP, ...
    records.update({f"CAL_{n}": rec for n, rec in (doc.get("calibration") or {}).items()})
    names = [f"{prefix}_{n.upper()}" for n in records]
    lines = [f"# MODULES {' '.join(names)}", f"# SAMPLING RATE {int(round(doc['fs_hz']))}", "#"]
    for module, (name, rec) in zip(names, records.items()):
        z = [complex(*r) / (2 * np.pi) for r in rec["zpk"]["zeros_rad_s"]]
        p = [complex(*r) / (2 * np.pi) for r in rec["zpk"]["poles_rad_s"]]
        fmt = lambda rs: ";".join(f"{-r.real:.10g}" + (f"+i*{-r.imag:.10g}" if r.imag else "") for r in rs)
        lines.append(f'# DESIGN {module} 0 zpk([{fmt(z)}],[{fmt(p)}],{rec["zpk"]["gain"]:.12g},"n")')
        gain, coefs = 1.0, []
        for b0, b1, b2, a0, a1, a2 in rec["sos"]:
            if b0 != 0:
                gain *= b0 / a0
                coefs.append((a1 / a0, a2 / a0, b1 / b0, b2 / b0))
            else:  # b0 = 0 cannot be written as gain * (1 + b1 z^-1 + b2 z^-2)
                raise ValueError(f"{name}: a second-order section with b0 = 0 has no foton form")
        n = len(coefs)
        first = " ".join(f"{c:.16e}" for c in coefs[0])
        lines.append(f"{module} 0 21 {n} 0 0 {name} {gain:.16e} {first}")
        for c in coefs[1:]:
            lines.append("    " + " ".join(f"{x:.16e}" for x in c))
    return "\n".join(lines) + "\n"
