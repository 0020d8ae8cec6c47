"""What runs on the hardware-in-the-loop machine: the controller's hot path, the SOS filters, the strict
filters.json reader, the sensor emulators, coloured noise, the stepping platform, the ground sources.

May import: numpy, the standard library and offline_opt.errors only (tested): no scipy, control, flint,
obspy, yaml or matplotlib.
"""
