# Sos Enattos (Sardinia), Einstein Telescope candidate site: Rayleigh-wave ground displacement PSD and phase speed.
# Floats are written 1.0e-14, never 1e-14 (PyYAML would read a string).
name: sos_enattos
psd_freq_hz: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 20.0, 30.0, 40.0, 50.0]
psd_m2_per_hz: [1.280210e-14, 2.009840e-14, 1.580500e-15, 3.155300e-16, 1.292410e-16, 4.950800e-17, 2.122700e-17, 7.850920e-18, 3.092510e-18, 1.611690e-18, 2.009840e-20, 1.580500e-21, 5.000810e-22, 2.048330e-22, 1.243590e-22, 1.339330e-22, 1.244290e-22, 9.779360e-23, 6.416240e-22, 4.010150e-22, 2.504930e-22, 7.925750e-22, 1.026600e-21]
rayleigh_f_hz: [0.01, 0.10, 0.30, 0.50, 1.00, 2.00, 3.00, 4.00, 5.00, 10.00, 20.00, 50.00]
rayleigh_speed_m_s: [3500.0, 3500.0, 3000.0, 2800.0, 2600.0, 2300.0, 2150.0, 1950.0, 1650.0, 1200.0, 1000.0, 800.0]
sources:
  psd_freq_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_spectrum_SosEnattos.txt (first column)"
  psd_m2_per_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_spectrum_SosEnattos.txt (second column: a PSD in m^2/Hz)"
  rayleigh_f_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_dispersion_SosEnattos.txt (first column)"
  rayleigh_speed_m_s: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_dispersion_SosEnattos.txt (second column, m/s)"
