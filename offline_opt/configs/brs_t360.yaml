# BRS-T360: a BRS with interferometric readout senses theta, a Trillium 360 senses x (paper, Sec. 2).
# Every section says where its numbers come from.  Floats are written 5.0e-6, never 5e-6.
name: brs_t360
description: "ISI platform with a BRS (interferometric readout) for tilt, a T360 for translation, HoQI displacement sensors"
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
  kind: brs_t360
  source: "displacement_lever_arm_m = r_s, the blade-tip radius where the ISI's vertical sensors sit (our choice)"
  displacement_lever_arm_m: 0.300
  brs:
    source: "period 120 s: BRS beam balances have 120-300 s periods (M. P. Ross, public BRS page, checked); I_beam 0.59 kg m^2, Q 3000, 0.45 m readout arm from memory of Venkateswara et al. 2014 (RSI 85 015005), not checked; HoQI readout as the paper's upgrade (Mitchell et al. 2024)"
    I_beam: 0.59
    period_s: 120.0
    q_flexure: 3000.0
    arm_m: 0.45
    temperature: 293.0
    mode_q: 10.0
  t360:
    source: "no public T360 table could be checked; Trillium 240 specification self-noise (B. Lantz, SEI_sensor_noise.m, checked in noise_anchors.md) converted to acceleration, a = (2 pi f)^2 x"
    freq_hz: [1.0e-2, 1.0e-1, 1.0, 10.0]
    accel_asd_nm_s2: [0.5527, 0.3119, 0.4343, 3.948]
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
  source: "orders: etiso sweep (2 starts a trial, max_sensitivity 3: best cost 36.8; the paper's Table 2 orders K_x/K_theta/H_x/H_theta = 8/6/7/3 gave no feasible design in 2 starts with our optimiser); gamma_theta ours and relaxed, as the paper allows (Sec. 3: theta residual within 150x xi_theta; xi_theta is far lower with the BRS, and 30 was not reached: best stable 101.8 over 4 starts); margin below the slowest tilt-regularisation pole (6.3e-4 rad/s); delay_samples = 1 sample of compute + 1/2 of zero-order hold; coupled_min_damping 0.3: the loop the ISI cross terms close had a pole at 0.18 Hz damped 0.002, a resonance 1000x above the open loop in the graph that P (SISO diagonal) never weighs; 0.05 still left a 0.24 Hz resonance (x 10.8x the open loop, in the microseism) in the 30-start design; 0.3 (8 starts) cost 2 % on P; max_sensitivity 3 keeps at least 19 deg of phase margin on the delayed design plant (without it the x loop kept 0.3 deg when sampled); min_damping 0.002, below the ISI modes' own 0.005 so that a mode the loop leaves alone never binds, keeps fast loop poles clear of what the discretisation moves them by (about 0.005 rad/s at 16 Hz, seen)"
  orders:
    K_x: 4
    K_theta: 4
    H_x: 2
    H_theta: 2
  gamma_theta: 150.0
  stability_margin: 3.0e-4
  max_iter: 100
  delay_samples: 1.5
  min_damping: 0.002
  max_sensitivity: 3.0
  coupled_min_damping: 0.3
