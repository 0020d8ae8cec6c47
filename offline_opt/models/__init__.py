"""Physics and noise models: the ISI platform, the OmniSens reference mass, the BRS, the T360, the HoQI,
ground motion and tilt, their ASDs per loop, and the configuration that holds their parameters.

May import: offline_opt.config, offline_opt.errors, offline_opt.statespace, offline_opt.runtime (to build
the emulators' streams), numpy, scipy, obspy.  Never the plant, synthesis, export or analysis.
"""
