# OmniSens behind the instrument chain a rig has (offline_opt/models/instruments.py): each sensor emits
# volts through its instrument's response and a 24-bit ADC with its AA filter, the controller undoes the
# responses with its calibration filters, and its commands leave through a 20-bit DAC and an AI filter.
# Every number of the chain is its default, each with its source in the code.
extends: omnisens
name: omnisens_chain
description: "OmniSens, the platform read and driven through instrument responses, converters and calibration"
chain:
  response: instrument
