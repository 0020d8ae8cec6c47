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
