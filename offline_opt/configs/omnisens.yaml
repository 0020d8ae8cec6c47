# OmniSens: one suspended reference mass senses x and theta (paper, Sec. 2 and Appendix A).
# Every section says where its numbers come from.  Floats are written 5.0e-6, never 5e-6.
name: omnisens
description: "ISI platform with the OmniSens 6D reference mass and HoQI displacement sensors"
isi:
  source: "paper, Appendix B table (OmniSens ISI); damping_ratio is ours (Q = 100)"
  m_u: 415.35
  m_s: 209.65
  J_yy: 72.4
  r_s: 0.300
  z_cog: 0.6949
  z_lzmp: 0.6128
  z_s: 0.900
  k_xx: 1.37e+4
  k_zz: 3.34e+4
  g: 9.81
  damping_ratio: 0.005
ground:
  source: "parametric high-noise deep-site model (offline_opt/ground.py); microseism about 2x the Sos Enattos Rayleigh ASD, Rayleigh speeds of Sos Enattos (shared/reference/noise_anchors.md)"
  lf_asd: 1.0e-6
  lf_f_hz: 1.0e-2
  lf_slope: 2.0
  ms_asd: 3.0e-7
  ms_f_hz: 0.18
  ms_sigma: 0.6
  hf_asd: 5.0e-9
  hf_f_hz: 1.0
  hf_slope: 2.0
  rayleigh_f_hz: [0.1, 1.0, 10.0]
  rayleigh_speed_m_s: [3500.0, 2600.0, 1200.0]
hoqi:
  source: "Cooper et al. 2018 (CQG 35 095007): ~2e-14 m/rtHz white, ~7e-11 m/rtHz at 10 mHz (noise_anchors.md, from memory); slope 1.5 ours"
  floor_asd: 2.0e-14
  asd_at_ref: 7.0e-11
  f_ref_hz: 1.0e-2
  slope: 1.5
sensors:
  kind: omnisens
  source: "displacement_lever_arm_m = r_s, the blade-tip radius where the ISI's vertical sensors sit (our choice)"
  displacement_lever_arm_m: 0.300
  reference_mass:
    source: "paper, Appendix A table; temperature 293 K; p_r = sqrt(I_m/m), c_ls1 = p_l (ours, see reference_mass.py)"
    g: 9.834
    p_l: 0.7
    p_d: -1.8e-4
    kappa_el: 0.019
    m: 3.8
    I_m: 0.95
    phi_eff: 1.0e-6
    temperature: 293.0
    mode_q: 10.0
weights:
  source: "paper, Sec. 3: alpha = 0.5; lambda_x corners ours (pole and zero below the 1.1 Hz table mode, DC gain 10)"
  alpha: 0.5
  oustaloup_sections_per_decade: 1.5
  lambda_pole_hz: 0.05
  lambda_zero_hz: 0.5
fit:
  band_hz: [1.0e-2, 1.0e+2]
  target_db: 1.0
  max_order: 12
  per_decade: 40
  tilt_eps_hz: 1.0e-4
  g_tilt: 9.81
synthesis:
  source: "orders: etiso sweep (2 starts a trial, max_sensitivity 3: best cost 5768; the paper's Table 2 orders K_x/K_theta/H_x/H_theta = 6/4/6/1 gave 56 620 starts with our optimiser); gamma_theta ours (theta residual within 30x xi_theta at every frequency); margin below the slowest tilt-regularisation pole (6.3e-4 rad/s); delay_samples = 1 sample of compute + 1/2 of zero-order hold; max_sensitivity 3 keeps at least 19 deg of phase margin on the delayed design plant (without it the x loop kept 0.3 deg when sampled); coupled_min_damping 0.3: without it the 30-start design had a coupled-platform pole near 0.025 Hz (graph: x 10.9x and theta 120x the open loop there); 0.3 (8 starts) cost 25 % on P (299 against 244) and left x at most 2x the open loop below 1 Hz; min_damping 0.002, below the ISI modes' own 0.005 so that a mode the loop leaves alone never binds, keeps fast loop poles clear of what the discretisation moves them by (about 0.005 rad/s at 16 Hz, seen)"
  orders:
    K_x: 4
    K_theta: 3
    H_x: 2
    H_theta: 3
  gamma_theta: 30.0
  stability_margin: 3.0e-4
  max_iter: 100
  delay_samples: 1.5
  min_damping: 0.002
  max_sensitivity: 3.0
  coupled_min_damping: 0.3
