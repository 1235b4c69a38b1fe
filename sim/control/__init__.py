"""Tracking controller: ArtiSynth TrackingController (motion target, L2 regularisation and excitation damping
terms, excitation bounds, one QP per step) over the excitation response of the implicit step."""
