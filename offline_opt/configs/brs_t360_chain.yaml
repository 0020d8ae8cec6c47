# BRS-T360 behind the instrument chain a rig has (offline_opt/models/instruments.py): each sensor emits
# volts through its instrument's response (the T360 a velocity seismometer, the BRS a torsion pendulum read
# against the platform) and a 24-bit ADC with its AA filter, the controller undoes the responses with its
# calibration filters, and its commands leave through a 20-bit DAC and an AI filter.  Every number of the
# chain is its default, each with its source in the code.
extends: brs_t360
name: brs_t360_chain
description: "BRS-T360, the platform read and driven through instrument responses, converters and calibration"
chain:
  response: instrument
# Below the design band: the BRS's noise, through the tilt subtraction's g/omega^2, drove the platform's x to
# 300x the open loop at 1-10 mHz, and a 600 s run walked off (docs/instrument_chain.md, finding 5).  The noise
# fits reach 1 mHz, and the low-frequency rule holds x and theta there.
fit:
  noise_bottom_hz: 1.0e-3
  sources:
    noise_bottom_hz: "assumed: the noise colourings fitted from 1 mHz, where the low-frequency rule looks (a decade below the design band)"
synthesis:
  low_frequency_ratio: 10.0
  low_frequency_from_hz: 1.0e-3
  low_frequency_to_hz: 1.0e-2
  sources:
    low_frequency_ratio: "assumed: closed over open loop at most 10 in every 1/3-octave band of 1-10 mHz: 2 left x over the microseism 16x xi (docs/instrument_chain.md, The drift below the band); 10 kept a 600 s run inside every converter's range"
    low_frequency_from_hz: "assumed: 1 mHz, a decade below the design band"
    low_frequency_to_hz: "assumed: 10 mHz, the design band's bottom"
