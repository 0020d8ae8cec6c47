# OmniSens: one suspended reference mass senses x and theta (paper, Sec. 2 and Appendix A).
# Every number says where it comes from (sources: "checked: ..." a public figure read, with where, or
# "assumed: ..." ours, with the reason).  Floats are written 5.0e-6, never 5e-6.
name: omnisens
description: "ISI platform with the OmniSens 6D reference mass and HoQI displacement sensors"
isi:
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
  sources:
    m_u: "checked: paper, Appendix B table (moving mass of platform, 415.35 kg)"
    m_s: "checked: paper, Appendix B table (moving mass of payload, 209.65 kg)"
    J_yy: "checked: paper, Appendix B table (J_yy = 72.4 kg m^2)"
    r_s: "checked: paper, Appendix B table (blade-spring tip radius 300 mm)"
    z_cog: "checked: paper, Appendix B table (z_CoG = 694.9 mm)"
    z_lzmp: "checked: paper, Appendix B table (z_LZMP = 612.8 mm)"
    z_s: "checked: paper, Appendix B table (payload CoG z_s = 900 mm)"
    k_xx: "checked: paper, Appendix B table (flexure k_xx = 1.37e4 N/m, from FEA)"
    k_zz: "checked: paper, Appendix B table (blade spring k_zz = 3.34e4 N/m, from FEA)"
    g: "assumed: standard gravity; Appendix B gives none (the paper's Appendix A uses 9.834)"
    damping_ratio: "assumed: a flexure Q of 100 on both coupled modes; the paper's model is undamped"
ground:
  site: sos_enattos
  smoothing_decades: 0.03
  sources:
    smoothing_decades: "assumed: the site table's log ASD averaged over a Gaussian of 0.03 decade: its 0.1-Hz and 1-Hz steps and the 10 Hz line, one step wide, would need colouring filters of 18 states; it moves the file's values by at most 0.2 dB at 0.1, 0.5 and 1 Hz, 0.8 dB at the 0.2 Hz microseism peak and 2 dB at the 10 Hz line"
    site: "checked: the Sos Enattos Rayleigh-wave PSD and dispersion of the ET-NoiseBudget files (public copy lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/; configs/sites/sos_enattos.yaml): an ET candidate site's measured spectrum, as the paper designs on measured site data (its LNGS GIGS 90th percentile is not public here); below the file's 0.1 Hz the ratio to Peterson's NLNM there is held and above 50 Hz the acceleration is held flat (assumed)"
hoqi:
  freq_hz: [0.01, 0.03, 0.1, 0.2, 0.5, 1.0, 10.0, 100.0, 300.0]
  asd_m: [1.4142e-11, 3.5355e-12, 7.0711e-13, 4.2426e-13, 2.1213e-13, 1.4142e-13, 4.2426e-14, 1.4142e-14, 1.4142e-14]
  sources:
    freq_hz: "checked: pygwinc 0.6.2, gwinc/noise/seismic.py, seismic_BSC_ISI_6D: the frequencies of its rotation self-noise table (SEI_F)"
    asd_m: "checked: pygwinc 0.6.2 seismic_BSC_ISI_6D rotation self-noise (SEI_R_self: 2e-11, 5e-12, 1e-12, 6e-13, 3e-13, 2e-13, 6e-14, 2e-14, 2e-14 rad/rtHz; a 6D interferometric isolator after Mow-Lowry and Martynov, arXiv 1801.01468), referred to one interferometer's displacement through the OmniSens tilt readout: n = theta sqrt(2) p_r with p_r = 0.5 m (assumed, sensors.reference_mass.p_r). No public HoQI measurement was found (the paper fits Mitchell et al. 2024)"
sensors:
  kind: omnisens
  displacement_lever_arm_m: 0.300
  sources:
    displacement_lever_arm_m: "assumed: r_s, the blade-tip radius where the ISI's vertical displacement sensors sit"
  reference_mass:
    g: 9.834
    p_l: 0.7
    p_d: -1.8e-4
    kappa_el: 0.019
    m: 3.8
    I_m: 0.95
    phi_eff: 1.0e-6
    temperature: 293.0
    mode_q: 10.0
    p_r: 0.5
    c_ls1: 0.7
    sources:
      g: "checked: paper, Appendix A table (g = 9.834 m/s^2)"
      p_l: "checked: paper, Appendix A table (pendulum length 0.7 m)"
      p_d: "checked: paper, Appendix A table (second length -1.8e-4 m)"
      kappa_el: "checked: paper, Appendix A table (bottom spring coefficient 0.019 kg m^2/s^2)"
      m: "checked: paper, Appendix A table (mass 3.8 kg)"
      I_m: "checked: paper, Appendix A table (moment of inertia 0.95 kg m^2)"
      phi_eff: "checked: paper, Appendix A table (effective loss angle 1e-6 rad)"
      temperature: "assumed: room temperature, 293 K (the paper's thermal torque is at room temperature)"
      mode_q: "assumed: Q = 10 given to the pendulum and tilt modes in the noise referral (the paper's model is undamped)"
      p_r: "assumed: the vertical sensors at the mass's radius of gyration, sqrt(I_m/m) = 0.5 m (the paper leaves p_r open)"
      c_ls1: "assumed: the horizontal sensors at the height of the mass, c_ls1 = p_l (the paper leaves it open)"
weights:
  alpha: 0.5
  oustaloup_sections_per_decade: 1.5
  lambda_pole_hz: 0.05
  lambda_zero_hz: 0.5
  rolloff_hz: 100.0
  rolloff_order: 4
  sources:
    alpha: "checked: paper, Sec. 3 (alpha = 0.5, the value used in the study)"
    oustaloup_sections_per_decade: "assumed: 1.5 sections a decade keeps the weight within 0.1 dB of f^-alpha in band (Oustaloup 2000; etiso models reports it)"
    lambda_pole_hz: "assumed: the paper puts lambda_x's pole below the table resonance and gives no number; 0.05 Hz"
    lambda_zero_hz: "assumed: lambda_x's zero at 0.5 Hz, a DC gain of 10 on the open-loop motion below the pole"
    rolloff_hz: "assumed: the f^-alpha emphasis holds up to the design band's top, 100 Hz (fs/10 at the node's 1024 Hz: the 1.5-sample delay costs 53 deg there), and is rolled off beyond it, so the cost is what the sampled loop can change (docs/optimiser.md, The cost)"
    rolloff_order: "assumed: a 4th-order Butterworth: beyond 100 Hz the weighted open loop falls as f^-8, so the part of the cost no controller changes stays a few per cent"
fit:
  band_hz: [1.0e-2, 1.0e+2]
  target_db: 1.0
  max_order: 20
  per_decade: 40
  tilt_eps_hz: 1.0e-4
  g_tilt: 9.81
  noise_top_hz: 512.0
  sources:
    band_hz: "assumed: the design band, 10 mHz to 100 Hz"
    target_db: "assumed: every colouring filter and weight within 1 dB of its ASD over the band"
    max_order: "assumed: up to 20 states a fit (the site spectra's measured structure needs 16-17 to reach 1 dB)"
    per_decade: "assumed: 40 fit points a decade (the error is judged on a grid 4x denser)"
    tilt_eps_hz: "assumed: T = -g/s^2 regularised two decades below the band (offline_opt/models/tilt.py)"
    g_tilt: "assumed: standard gravity in the tilt coupling"
    noise_top_hz: "assumed: the ground and sensor-noise colourings are fitted up to the node's Nyquist (512 Hz at 1024 Hz), where the high-frequency rule compares closed and open loop; the weights stay on band_hz"
synthesis:
  orders:
    K_x: 4
    K_theta: 3
    H_x: 2
    H_theta: 3
  gamma_theta: 10.0
  stability_margin: 3.0e-4
  max_iter: 100
  delay_samples: 1.5
  min_damping: 0.002
  max_sensitivity: 3.0
  coupled_min_damping: 0.3
  design_plant: coupled
  tilt_subtraction: true
  actuator_decoupling: true
  high_frequency_ratio: 2.0
  high_frequency_from_hz: 10.0
  sources:
    high_frequency_ratio: "checked: the paper's finite-UGF rule (Sec. 3: the loops must not inject sensing noise where it lies above the ground motion); its 'at most 2x the open loop' in each 1/3-octave band is ours (assumed), as the issue of the design on any machine sets it"
    high_frequency_from_hz: "assumed: from 10 Hz, above the platform modes and the microseism, up to the node's Nyquist frequency"
    design_plant: "assumed: the coupled ISI the node graph runs (Appendix B's K with its cross terms), with its own xi; the paper's diagonal P stays an option (docs/coupled.md compares them on the graph)"
    tilt_subtraction: "assumed: the x inertial sensor corrected as x_in - T theta_in before the blend (BRS tilt-subtraction practice): on the graph, 4 starts, x 0.1-0.5 Hz / xi 1.14 with both options, 4.6 with neither (3 of 4 starts stable), every start unstable with actuator decoupling alone (docs/coupled.md)"
    actuator_decoupling: "assumed: actuation in the ISI's static Cartesian basis (LIGO ISI practice), together with tilt subtraction: on the graph, 4 starts, x 0.1-0.5 Hz / xi 1.14 and theta 1.0 with it, 1.74 and 7.4 with tilt subtraction alone; alone it leaves every start unstable on the graph (docs/coupled.md)"
    orders: "assumed: etiso sweep (2 starts a trial, max_sensitivity 3: best cost 5768); the paper's Table 2 orders 6/4/6/1 gave 56 620 with our optimiser"
    gamma_theta: "assumed: theta residual within 10x the coupled xi_theta at every frequency (the paper sets gamma_1 'in a relaxed way', no value). At 30 the bound was active and theta sat 4.9x above xi on a log average over 10 mHz-100 Hz; at 10 it is 2.2x, for 0.8 % more in-band x cost (docs/optimiser.md, 'The theta bound')"
    stability_margin: "assumed: below the slowest tilt-regularisation pole (6.3e-4 rad/s)"
    max_iter: "assumed: SLSQP iterations per local round"
    delay_samples: "assumed: one sample of compute plus half a sample of zero-order hold at the node rate"
    min_damping: "assumed: below the ISI modes' own 0.005, so that a mode the loop leaves alone never binds; keeps fast loop poles clear of what the discretisation moves them by (about 0.005 rad/s at 16 Hz, seen)"
    max_sensitivity: "assumed: |S| <= 3 keeps at least 19 deg of phase margin on the delayed design plant (without it the x loop kept 0.3 deg when sampled)"
    coupled_min_damping: "assumed: 0.3: without it the 30-start design had a coupled-platform pole near 0.025 Hz (graph: x 10.9x and theta 120x the open loop there)"
