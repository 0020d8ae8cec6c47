"""The generalized plant and what it is made of: colouring fits, the f^-alpha weight, the acausal optimum,
P itself, and the node graph's sampled model (the same physics at the node rate).

May import: offline_opt.models, offline_opt.runtime, offline_opt.config, offline_opt.statespace, numpy, scipy.
"""
