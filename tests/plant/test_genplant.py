"""The generalized plant against the paper's loop-analysis formulas (Sec. 3, Appendix C)."""
import numpy as np
import pytest

from conftest import plant_for
from offline_opt.plant.genplant import INPUTS, OUTPUTS, close_loop, lft_response
from offline_opt.statespace import zpk_to_ss
from offline_opt.models.tilt import tilt_coupling_regularised


@pytest.mark.parametrize("which", ["coupled", "paper"])  # the paper's structure: the diagonal ISI
def test_contract_names_and_properties(which):
    plant = plant_for("omnisens", which)
    assert plant.inputs == INPUTS == ("w_theta_dist", "w_theta_sens", "w_theta_disp", "w_x_dist", "w_x_sens",
                                      "w_x_disp", "u1", "u2", "u3", "u4")
    assert plant.outputs == OUTPUTS == ("z1", "z2", "y1", "y2", "y3", "y4")
    assert plant.coupled == (which == "coupled")
    P = plant.ss
    assert P.shape == (6, 10)
    assert np.all(plant.poles().real < 0)  # P's poles block by block (GeneralizedPlant.poles)
    # z has no direct feedthrough, so the closed-loop H2 norm is finite.
    assert np.all(P.D[:2] == 0)
    # No pole at (or numerically near) s = 0: the slowest tilt pole sits at -2 pi 1e-4 rad/s.
    assert np.min(np.abs(plant.poles())) >= 2 * np.pi * 1e-4 * 0.99


def _random_filters(rng):
    """Random stable, proper SISO filters in P's units: high-pass H, lead-lag K."""
    def hp(order):
        w = 2 * np.pi * rng.uniform(0.05, 0.5)
        return zpk_to_ss([0.0] * order, [-w * rng.uniform(0.5, 2)] * order, 1.0)

    def k():
        wz, wp = 2 * np.pi * rng.uniform(0.05, 0.3), 2 * np.pi * rng.uniform(3, 10)
        return zpk_to_ss([-wz, -wz], [-wp, -wp, -2 * np.pi * 0.01], rng.uniform(50, 200) * wp**2 * 0.01)

    return hp(rng.integers(1, 3)), k(), hp(rng.integers(1, 4)), k()


def test_state_space_plant_equals_the_block_assembly(plant):
    """P as one state-space model against P assembled per frequency from its blocks."""
    f = np.logspace(-2, 2, 41)
    P_ss, P_blocks = plant.ss.freqresp(f), plant.freqresp(f)
    scale = np.abs(P_blocks).max(axis=(1, 2), keepdims=True)
    # Relative to the largest entry of each output row (structural zeros stay zero); the
    # weights' realisations span nine decades of gain and hold ~1e-6 of it at 10 mHz.
    err = np.abs(P_ss - P_blocks) / scale
    assert err.max() < 1e-5


def _expected_blocks(plant, f):
    """Each block's response, computed independently of P: fits from their roots, the ISI from its model."""
    from offline_opt.models.noise_models import NoiseModels

    nm = NoiseModels(plant.config)
    s2 = (2j * np.pi * f) ** 2
    b = {name: plant.fits[name].response(f) for name in ("eta_theta_sens", "eta_theta_disp", "eta_x_sens", "eta_x_disp")
         if name in plant.fits}
    b["eta_theta_dist"] = plant.fits["g_theta"].response(f) * nm.transmissibility("theta", f)
    b["eta_x_dist"] = plant.fits["g_x"].response(f) * nm.lambda_x(f) * nm.transmissibility("x", f)
    act = nm.isi.actuator_to_platform().freqresp(f)
    b["p_theta"] = plant.config.isi.J_yy * act[1, 1]
    b["p_x"] = plant.config.isi.m_u * act[0, 0]
    b["W_theta"] = plant.fits["W_theta"].response(f) * s2  # the weights act on acceleration
    b["W_x"] = plant.fits["W_x"].response(f) * plant.weight_alpha.response(f) * s2
    b["T"] = tilt_coupling_regularised(f, plant.config.fit.g_tilt, plant.config.fit.tilt_eps_hz)
    return b


@pytest.mark.parametrize("path", ["frequency", "state_space"])
def test_closed_loop_matches_the_papers_loop_analysis(paper_plant, path):
    plant = paper_plant
    rng = np.random.default_rng(2024)
    f = np.logspace(-2, 2, 60)
    # The state-space path inherits the weights' ~1e-3 relative error at 10 mHz (0.01 dB).
    rtol, floor_rel = (1e-9, 1e-12) if path == "frequency" else (2e-3, 1e-6)
    b = _expected_blocks(plant, f)
    for _ in range(3):
        filters = _random_filters(rng)
        Ht, Kt, Hx, Kx = (flt.freqresp(f)[0, 0] for flt in filters)
        if path == "frequency":
            cl = lft_response(plant.freqresp(f), [Ht, Kt, Hx, Kx])
        else:
            cl = close_loop(plant.ss, list(filters)).freqresp(f)
        St = 1 / (1 + Kt * b["p_theta"])
        Sx = 1 / (1 + Kx * b["p_x"])
        Wt, Wx, T = b["W_theta"], b["W_x"], b["T"]
        # Absolute floor relative to the largest entry of each row, not of each tiny entry.
        floor = floor_rel * np.abs(cl[:2, :6]).max(axis=(1, 2))
        # z1, the paper's expression per input: W (eta_dist S + (eta_disp (1-H) + eta_sens H)(1-S)), signs as P~.
        theta = {
            "w_theta_dist": b["eta_theta_dist"] * St,
            "w_theta_sens": -b["eta_theta_sens"] * Ht * (1 - St),
            "w_theta_disp": -b["eta_theta_disp"] * (1 - Ht) * (1 - St),
        }
        for name, th in theta.items():
            j = INPUTS.index(name)
            assert np.allclose(cl[0, j], Wt * th, rtol=rtol, atol=floor[0]), name
            # The x-loop analogue carries the tilt into x through H_x: x = -(1 - S_x) H_x T theta.
            assert np.allclose(cl[1, j], -Wx * (1 - Sx) * Hx * T * th, rtol=rtol, atol=floor[1]), name
        x = {
            "w_x_dist": b["eta_x_dist"] * Sx,
            "w_x_sens": -b["eta_x_sens"] * Hx * (1 - Sx),
            "w_x_disp": -b["eta_x_disp"] * (1 - Hx) * (1 - Sx),
        }
        for name, xx in x.items():
            j = INPUTS.index(name)
            assert np.allclose(cl[1, j], Wx * xx, rtol=rtol, atol=floor[1]), name
            assert np.allclose(cl[0, j], 0, atol=floor[0]), name  # no x-to-theta coupling (paper's assumption)
        # Magnitudes only, as the paper writes them (all inputs white, unit intensity):
        z1_power = sum(np.abs(cl[0, INPUTS.index(n)]) ** 2 for n in theta)
        paper = np.abs(Wt) ** 2 * (np.abs(b["eta_theta_dist"] * St) ** 2
                                   + np.abs(b["eta_theta_disp"] * (1 - Ht) * (1 - St)) ** 2
                                   + np.abs(b["eta_theta_sens"] * Ht * (1 - St)) ** 2)
        assert np.allclose(z1_power, paper, rtol=rtol, atol=floor[0] ** 2)


def _antiresonances_hz(nm, loop: str) -> np.ndarray:
    """The zeros of the ISI's diagonal transmissibility G~ (between its two modes): the paper's dist has a
    notch of the modes' width there (Q = 100), narrower than any fit's check grid, carrying no power."""
    from offline_opt.statespace import ss_to_zpk

    i = 0 if loop == "x" else 1
    zeros = ss_to_zpk(nm.isi.ground_to_platform().select([i], [i]))[0]
    return np.abs(zeros[np.abs(zeros.imag) > 0]) / (2 * np.pi)


def test_the_papers_blocks_reproduce_the_noise_models(paper_plant):
    """Every block of the paper's P within 1 dB of its noise model on a dense grid, but within 1 % of the ISI's
    antiresonances, where the diagonal transmissibility (and with it xi, where it is the minimum) has a notch
    of the modes' width that no colouring filter follows."""
    from offline_opt.models.noise_models import NoiseModels

    plant = paper_plant
    nm = NoiseModels(plant.config)
    lo, hi = plant.config.fit.band_hz
    f = np.logspace(np.log10(lo), np.log10(hi), 2000)
    notches = np.concatenate([_antiresonances_hz(nm, loop) for loop in ("x", "theta")])
    assert notches.size and np.all((notches > 1.0) & (notches < 2.0))
    f = f[np.all(np.abs(np.log(f[:, None] / notches[None, :])) > 0.01, axis=1)]
    for loop in ("theta", "x"):
        for src in ("dist", "disp", "sens"):
            model = 1e9 * nm.asd(loop, src, f)
            block = np.abs(plant.blocks[f"eta_{loop}_{src}"].freqresp(f)[0, 0])
            assert np.max(np.abs(20 * np.log10(block / model))) <= 1.0, (loop, src)
        # The weights within 1.7 dB: on Sos Enattos the paper's xi_theta follows the ISI's lightly damped modes,
        # where its dist is the minimum, and the W_theta fits end at 20 states with 1.34 dB (OmniSens) and
        # 1.53 dB (BRS-T360) on the fit's check grid (160 a decade, what etiso models reports), 1.34 and 1.66 dB
        # on this one (500 a decade); the shipped coupled plant's weights are within 1 dB (next test).
        xi = 1e9 * nm.xi(loop, f)
        w = np.abs(plant.fits[f"W_{loop}"].response(f)) * (2 * np.pi * f) ** 2
        assert np.max(np.abs(20 * np.log10(w * xi))) <= 1.7, loop


def test_the_coupled_plants_blocks_are_the_graphs_sources_and_the_coupled_xi(plant):
    """Coupled P: its noise inputs are the graph's six sources (offline_opt.models.sources) within 1 dB, the
    ground x with the design weight lambda_x, and its weights follow 1 / xi of the coupled ISI."""
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.models.sources import source

    nm = NoiseModels(plant.config)
    lo, hi = plant.config.fit.band_hz
    f = np.logspace(np.log10(lo), np.log10(hi), 120)
    expected = {"ground_x": source("x_g").asd(nm, f) * np.abs(nm.lambda_x(f)), "ground_theta": source("theta_g").asd(nm, f),
                "hoqi_x": source("hoqi_x").asd(nm, f), "hoqi_theta": source("hoqi_theta").asd(nm, f),
                "eta_x_sens": source("inertial_x").asd(nm, f), "eta_theta_sens": source("inertial_theta").asd(nm, f)}
    for name, model in expected.items():
        block = np.abs(plant.blocks[name].freqresp(f)[0, 0]) / 1e9
        assert np.max(np.abs(20 * np.log10(block / model))) <= 1.0, name
    for loop in ("theta", "x"):
        xi = 1e9 * nm.xi(loop, f, coupled=True)
        w = np.abs(plant.fits[f"W_{loop}"].response(f)) * (2 * np.pi * f) ** 2
        assert np.max(np.abs(20 * np.log10(w * xi))) <= 1.0, loop


def test_plant_actuation_is_in_the_acceleration_basis(plant):
    """p_theta = J theta/tau and p_x = m x/F: a unit-inertia oscillator, -1/omega^2 at high frequency."""
    f = 200.0
    for name in ("p_theta", "p_x"):
        h = plant.blocks[name].freqresp([f])[0, 0, 0]
        assert h.real == pytest.approx(-1 / (2 * np.pi * f) ** 2, rel=2e-3)
    assert plant.to_si["K_x"] == plant.config.isi.m_u and plant.to_si["K_theta"] == plant.config.isi.J_yy




@pytest.mark.slow
@pytest.mark.parametrize("structure", [{"tilt_subtraction": t, "actuator_decoupling": a}
                                       for t in (False, True) for a in (False, True)])
def test_the_coupled_plant_closes_the_loop_the_platform_does(structure):
    """design_plant = coupled: P closed by the filters against the 2x2 ISI and the graph's sensors closed by hand.

    Ground only, per frequency: x_disp = x - x_g, theta_disp = theta - theta_g, x_in = x + T theta (with tilt
    subtraction x_in - T theta_in = x), theta_in = theta; u2 = K_theta(theta_disp + H_theta(theta_in -
    theta_disp)), u4 = K_x(x_disp + H_x(x_in - x_disp)); [x, theta] = G_g g - p_c A [u4, u2], A the
    actuation matrix.  So (I + p_c A M) [x, theta] = G_g g + p_c A D g with M the platform's and D the
    ground's way into [u4, u2].  G_g, p_c and A from the ISI model (offline_opt.models.isi), not from P.
    """
    from conftest import config_for
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.plant.genplant import build_generalized_plant

    gp = build_generalized_plant(config_for("omnisens", design_plant="coupled", **structure))
    assert gp.coupled
    f = np.logspace(-2, 2, 50)
    P_ss, P_blocks = gp.ss.freqresp(f), gp.freqresp(f)
    assert (np.abs(P_ss - P_blocks) / np.abs(P_blocks).max(axis=(1, 2), keepdims=True)).max() < 1e-5
    nm = NoiseModels(gp.config)
    isi = nm.isi
    Gg = isi.ground_to_platform().freqresp(f)
    A = isi.decoupling_matrix() if structure["actuator_decoupling"] else np.eye(2)
    Pc = np.einsum("ijf,jk->ikf", isi.actuator_to_platform().freqresp(f),
                   A @ np.diag([gp.config.isi.m_u, gp.config.isi.J_yy]))
    b = _expected_blocks(gp, f)
    g = {"w_x_dist": (0, gp.fits["g_x"].response(f) * nm.lambda_x(f)), "w_theta_dist": (1, gp.fits["g_theta"].response(f))}
    filters = _random_filters(np.random.default_rng(7))
    Ht, Kt, Hx, Kx = (flt.freqresp(f)[0, 0] for flt in filters)
    cl = lft_response(P_blocks, [Ht, Kt, Hx, Kx])
    cl_ss = close_loop(gp.ss, list(filters)).freqresp(f)
    tilt_in_blend = 0.0 if structure["tilt_subtraction"] else 1.0
    for i in range(f.size):
        M = np.array([[Kx[i], Kx[i] * Hx[i] * b["T"][i] * tilt_in_blend], [0.0, Kt[i]]])
        D = np.array([[Kx[i] * (1 - Hx[i]), 0.0], [0.0, Kt[i] * (1 - Ht[i])]])
        R = np.linalg.solve(np.eye(2) + Pc[:, :, i] @ M, Gg[:, :, i] + Pc[:, :, i] @ D)
        for name, (col, shaping) in g.items():
            x, theta = R[:, col] * shaping[i]
            j = INPUTS.index(name)
            assert cl[1, j, i] == pytest.approx(b["W_x"][i] * x, rel=1e-9)
            assert cl[0, j, i] == pytest.approx(b["W_theta"][i] * theta, rel=1e-9)
            assert cl_ss[1, j, i] == pytest.approx(b["W_x"][i] * x, rel=2e-3)
    # the cross terms are there: ground tilt reaches x, which the diagonal plant never lets it
    assert np.max(np.abs(P_blocks[1, INPUTS.index("w_theta_dist")])) > 0


@pytest.mark.parametrize("config", ["omnisens", "brs_t360"])
def test_the_noise_colourings_follow_their_sources_up_to_the_nodes_nyquist(config):
    """The ground's and the sensors' colouring fits hold to 512 Hz (fit.noise_top_hz), not only over the design
    band: the high-frequency rule compares the closed with the open loop up to fs/2.  Fitted to 100 Hz, g_x was
    2.7x its source at 200 Hz and 15x at 512 Hz, and the rule passed on the design plant and failed in the bag."""
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.models.sources import source as graph_source
    from offline_opt.plant.genplant import NM

    gp = plant_for(config)
    nm = NoiseModels(gp.config)
    f = np.logspace(2, np.log10(512.0), 25)
    sources = {"g_x": NM * nm.ground("x", f), "g_theta": NM * nm.ground("theta", f), "hoqi": NM * nm.hoqi(f),
               "eta_x_sens": NM * graph_source("inertial_x").asd(nm, f),
               "eta_theta_sens": NM * graph_source("inertial_theta").asd(nm, f)}
    assert gp.config.fit.noise_top_hz == 512.0
    for name, asd in sources.items():
        ratio = np.abs(gp.fits[name].response(f)) / asd
        assert np.all(np.abs(20 * np.log10(ratio)) <= gp.config.fit.target_db + 0.05), (name, ratio.round(3))
