# Terziet (Euregio Meuse-Rhine), Einstein Telescope candidate site: Rayleigh-wave ground displacement PSD and phase speed.
# Floats are written 1.0e-14, never 1e-14 (PyYAML would read a string).
name: terziet
psd_freq_hz: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
psd_m2_per_hz: [6.416240e-15, 4.010150e-15, 1.980320e-15, 5.012690e-16, 1.539900e-16, 3.960640e-17, 1.603390e-17, 7.832320e-18, 4.889680e-18, 1.924870e-18, 1.604060e-19, 7.921280e-19, 7.519030e-19, 1.026600e-18, 1.980320e-18, 2.672320e-18, 4.699390e-18, 6.845550e-18, 3.208120e-18]
rayleigh_f_hz: [0.01, 0.10, 0.30, 0.50, 1.00, 2.00, 3.00, 5.00, 10.00, 20.00, 100.00]
rayleigh_speed_m_s: [3500.0, 3500.0, 3000.0, 2500.0, 1500.0, 1400.0, 1000.0, 400.0, 250.0, 250.0, 250.0]
sources:
  psd_freq_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_spectrum_Terziet.txt (first column)"
  psd_m2_per_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_spectrum_Terziet.txt (second column: a PSD in m^2/Hz; the file's last row, 4.4e-21 at 11 Hz, 700x below its 10 Hz value, is its cut-off and is left out)"
  rayleigh_f_hz: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_dispersion_Terziet.txt (first column)"
  rayleigh_speed_m_s: "checked: ET-NoiseBudget Rayleigh-wave spectra, public copy in the repository lpesenti/Archimedes_repo, ET-NoiseBudget-master/acoustic_spectra/rwave_dispersion_Terziet.txt (second column, m/s)"
