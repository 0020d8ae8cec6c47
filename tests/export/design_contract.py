"""What an exported design promises, read back from its files with numpy and scipy only.

Each check rebuilds a figure from one file by a route of its own and compares it with another file:

* ``filters.json``: each filter's state space, its zpk and its second-order sections describe one filter
  (the sections are the bilinear transform, exact at the warped frequency 2 fs tan(pi f / fs));
* ``filters_foton.txt``: its sections and its DESIGN zpk are those of filters.json;
* ``plant.npz``: closed by hand with the filters (scaled back, the Pade actuation delay added), it gives
  summary.json's H2 cost and H-infinity norm.
"""
import json
import re
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.signal

FILTERS = ("H_theta", "K_theta", "H_x", "K_x")
F_CHECK = np.logspace(-2, 2, 41)  # Hz


def ss_response(rec, s):
    A, B, C, D = (np.array(rec["ss"][k], float) for k in "ABCD")
    n = A.shape[0]
    if n == 0:
        return np.full(s.shape, D[0, 0], complex)
    return np.array([(C @ np.linalg.solve(si * np.eye(n) - A, B))[0, 0] + D[0, 0] for si in s])


def zpk_response(zeros, poles, gain, s):
    z = np.array([complex(*r) for r in zeros])
    p = np.array([complex(*r) for r in poles])
    return gain * np.array([np.prod(si - z) / np.prod(si - p) for si in s])


def close(a, b, rtol):
    return np.all(np.abs(a - b) <= rtol * np.abs(b) + 1e-300), np.max(np.abs(a - b) / np.abs(b))


def check_filters_json(doc):
    fs = doc["fs_hz"]
    s = 2j * np.pi * F_CHECK
    warped = 2j * fs * np.tan(np.pi * F_CHECK / fs)
    assert set(doc["filters"]) == set(FILTERS)
    for name in FILTERS:
        rec = doc["filters"][name]
        z = rec["zpk"]
        h_ss = ss_response(rec, s)
        ok, err = close(zpk_response(z["zeros_rad_s"], z["poles_rad_s"], z["gain"], s), h_ss, 1e-6)
        assert ok, (name, "zpk against ss", err)
        assert rec["order"] == len(z["poles_rad_s"]) == np.array(rec["ss"]["A"]).shape[0]
        _, h_sos = scipy.signal.sosfreqz(np.array(rec["sos"]), worN=F_CHECK, fs=fs)
        ok, err = close(h_sos, ss_response(rec, warped), 1e-6)
        assert ok, (name, "sections against ss at the warped frequency", err)


def _foton_root(token):
    """'re' or 're+i*im' (foton's complex form)."""
    re_part, _, im_part = token.partition("+i*")
    return complex(float(re_part), float(im_part) if im_part else 0.0)


def parse_foton(text):
    """{module: {"gain": g, "coefs": [(a1, a2, b1, b2), ...], "design": (zeros_hz, poles_hz, gain)}}, fs."""
    lines = text.splitlines()
    modules = lines[0].split()[2:]
    assert lines[0].startswith("# MODULES ")
    fs = float(re.fullmatch(r"# SAMPLING RATE (\d+)", lines[1]).group(1))
    out, current = {}, None
    for line in lines[2:]:
        if line.startswith("# DESIGN "):
            m = re.fullmatch(r'# DESIGN (\S+) 0 zpk\(\[(.*)\],\[(.*)\],(\S+),"n"\)', line)
            assert m, line
            roots = [[_foton_root(t) for t in g.split(";") if t] for g in (m.group(2), m.group(3))]
            out.setdefault(m.group(1), {})["design"] = (roots[0], roots[1], float(m.group(4)))
        elif line.strip() and not line.startswith("#"):
            parts = line.split()
            if parts[0] in modules:
                current = parts[0]
                assert parts[1:3] == ["0", "21"] and parts[4:6] == ["0", "0"], line
                n = int(parts[3])
                out[current].update(gain=float(parts[7]), coefs=[tuple(map(float, parts[8:12]))], n=n)
            else:
                out[current]["coefs"].append(tuple(map(float, parts)))
    assert list(out) == modules
    return out, fs


def check_foton(text, doc, prefix="ETISO"):
    mods, fs = parse_foton(text)
    assert fs == doc["fs_hz"]
    for name in FILTERS:
        rec, mod = doc["filters"][name], mods[f"{prefix}_{name.upper()}"]
        assert mod["n"] == len(mod["coefs"]) == len(rec["sos"])
        sos = np.array([[1.0, b1, b2, 1.0, a1, a2] for a1, a2, b1, b2 in mod["coefs"]])
        sos[0, :3] *= mod["gain"]
        _, h_foton = scipy.signal.sosfreqz(sos, worN=F_CHECK, fs=fs)
        _, h_json = scipy.signal.sosfreqz(np.array(rec["sos"]), worN=F_CHECK, fs=fs)
        ok, err = close(h_foton, h_json, 1e-9)
        assert ok, (name, "foton sections", err)
        zeros_hz, poles_hz, gain = mod["design"]
        # foton writes each root as its negative, in Hz: r (rad/s) = -2 pi v
        s = 2j * np.pi * F_CHECK
        h_design = gain * np.array([np.prod(si + 2 * np.pi * np.array(zeros_hz)) / np.prod(si + 2 * np.pi * np.array(poles_hz))
                                    for si in s])
        ok, err = close(h_design, ss_response(rec, s), 1e-6)
        assert ok, (name, "foton DESIGN zpk", err)


def pade(tau):
    """(1 - s tau/2)/(1 + s tau/2) = -1 + (4/tau)/(s + 2/tau)."""
    return np.array([[-2.0 / tau]]), np.array([[1.0]]), np.array([[4.0 / tau]]), np.array([[-1.0]])


def _block_diag_ss(parts):
    A = scipy.linalg.block_diag(*[p[0] for p in parts])
    B = scipy.linalg.block_diag(*[p[1] for p in parts])
    C = scipy.linalg.block_diag(*[p[2] for p in parts])
    D = scipy.linalg.block_diag(*[p[3] for p in parts])
    return A, B, C, D


def design_closed_loop(npz, doc, delay_s):
    """The closed loop w -> [z1, z2] of plant.npz with the filters of filters.json, u = K y (positive), the
    delay (1st-order Pade) on u2 and u4.  Returns A, B, C (D must be 0 for a finite H2 norm)."""
    factors = dict(zip(npz["to_si_names"].tolist(), npz["to_si_factors"].tolist()))
    inputs, outputs = npz["inputs"].tolist(), npz["outputs"].tolist()
    A, B, C, D = npz["A"], npz["B"], npz["C"], npz["D"]
    nw, nz = inputs.index("u1"), outputs.index("y1")
    # the controller K = diag(H_theta, K_theta, H_x, K_x) / factor, then the delay on its outputs 2 and 4
    parts = []
    for name in FILTERS:
        rec = doc["filters"][name]
        n = np.array(rec["ss"]["A"]).shape[0] if rec["ss"]["A"] else 0
        a = np.array(rec["ss"]["A"], float).reshape(n, n)
        b = np.array(rec["ss"]["B"], float).reshape(n, 1)
        c = np.array(rec["ss"]["C"], float).reshape(1, n) / factors[name]
        d = np.array(rec["ss"]["D"], float).reshape(1, 1) / factors[name]
        if name in ("K_theta", "K_x"):  # delay after the filter: series (filter then Pade)
            pa, pb, pc, pd = pade(delay_s)
            a = np.block([[a, np.zeros((n, 1))], [pb @ c, pa]])
            b = np.vstack([b, pb @ d])
            c = np.hstack([pd @ c, pc])
            d = pd @ d
        parts.append((a, b, c, d))
    Ak, Bk, Ck, Dk = _block_diag_ss(parts)
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    E = np.linalg.inv(np.eye(4) - Dk @ D22)
    Acl = np.block([[A + B2 @ E @ Dk @ C2, B2 @ E @ Ck],
                    [Bk @ (C2 + D22 @ E @ Dk @ C2), Ak + Bk @ D22 @ E @ Ck]])
    Bcl = np.vstack([B1 + B2 @ E @ Dk @ D21, Bk @ (D21 + D22 @ E @ Dk @ D21)])
    Ccl = np.hstack([C1 + D12 @ E @ Dk @ C2, D12 @ E @ Ck])
    Dcl = D11 + D12 @ E @ Dk @ D21
    return Acl, Bcl, Ccl, Dcl


def block_eigvals(A):
    """Eigenvalues of A as those of its diagonal blocks in block-triangular form (the strongly connected
    components of its sparsity graph, scipy.sparse.csgraph).  Exact in exact arithmetic; in floating point it
    keeps a weight's slow pole from being read off the whole 90-state matrix as a growing one (seen here:
    +0.036 /s from numpy.linalg.eigvals of a loop whose blocks are all stable)."""
    from scipy.sparse.csgraph import connected_components

    n_comp, labels = connected_components(A != 0, directed=True, connection="strong")
    return np.concatenate([np.linalg.eigvals(A[np.ix_(labels == i, labels == i)]) for i in range(n_comp)])


def check_plant_npz(out_dir, rtol_h2=1e-5):
    """plant.npz closed by hand reproduces summary.json's h2_cost (z2) and hinf_theta (z1)."""
    out_dir = Path(out_dir)
    npz = np.load(out_dir / "plant.npz")
    doc = json.loads((out_dir / "filters.json").read_text())
    summary = json.loads((out_dir / "summary.json").read_text())
    assert npz["outputs"].tolist() == ["z1", "z2", "y1", "y2", "y3", "y4"]
    assert npz["inputs"].tolist()[-4:] == ["u1", "u2", "u3", "u4"]
    assert npz["A"].shape[0] == summary["plant_states"]
    A, B, C, D = design_closed_loop(npz, doc, summary["design_delay_s"])
    assert np.max(block_eigvals(A).real) < 0, "the exported plant and filters do not close a stable loop"
    assert np.all(D == 0)
    # H2 of z2 by the frequency integral 2 int_0^inf |T(j 2 pi f)|^2 df (Parseval), trapezoid in ln f,
    # independent of the optimiser's Gramians.  The grid reaches 1e-8 Hz: the weights' slow poles (0.1 mHz)
    # hold 0.5 % of the cost below 1e-5 Hz.
    f = np.logspace(-8, 5, 6000)
    n = A.shape[0]
    resp = np.array([C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - A, B) for fi in f])  # (f, z, w)
    h2 = np.sqrt(np.trapezoid(2 * f * np.sum(np.abs(resp[:, 1, :]) ** 2, axis=1), np.log(f)))
    assert abs(h2 / summary["h2_cost"] - 1) < rtol_h2, (h2, summary["h2_cost"])
    peak = np.max(np.linalg.svd(resp[:, :1, :], compute_uv=False))
    assert peak <= summary["hinf_theta"] * (1 + 1e-6) and peak > 0.99 * summary["hinf_theta"], (peak, summary["hinf_theta"])
    return h2, peak
