"""The exported design: filters.json, the foton file, plant.npz, summary.json; the nominal design.

May import: offline_opt.synthesis, offline_opt.plant, offline_opt.models, offline_opt.atomic, numpy, scipy.
The strict reader of filters.json is the runtime's (offline_opt.runtime.filter_file).
"""
