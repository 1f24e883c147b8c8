"""Lower-face landmark model: 38 2D landmarks of a neutral average face and how rig values move them.

Layout (indices; the dlib 68-point numbering they correspond to in brackets):
   0- 8  jaw outline, right ear side to left, chin at 4          [dlib 4-12]
   9-17  nose: bridge 9-12 top to tip, nostril base 13-17 r->l   [dlib 27-35]
  18-29  outer lip contour, right corner 18, clockwise over the upper lip (top 21), left corner 24,
         back along the lower lip (bottom 27)                     [dlib 48-59]
  30-37  inner lip contour, right corner 30, upper 31-33, left corner 34, lower 35-37 [dlib 60-67]
Coordinates: face-normalised units, x to the viewer's right, y up, origin at the mouth centre;
mouth width 0.5 at rest. Output vectors interleave (x0, y0, x1, y1, ...) = 76 values.

Rig -> landmarks: each viseme has articulatory parameters (jaw open, lip width, rounding/protrusion,
upper-lip raise, lower-lip tuck, lip closure); a frame's parameters are the rig-weighted sum, with
the jaw part scaled by JA and the lip part by LI (JALI's field: 0.5 = neutral style), and each
parameter moves the landmarks along a fixed displacement basis. Displacements are relative to the
neutral face, as the paper's landmark stage predicts them.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .schema import CHANNEL_INDEX, COARTIC, N_VISEMES, VISEMES

N_LANDMARKS = 38
N_COORDS = 2 * N_LANDMARKS
PARAMS = ("jaw_open", "lip_width", "lip_round", "upper_raise", "lower_tuck", "lip_close")

# Articulatory parameters per viseme (0..1), a simple reading of the JALI viseme chart.
VISEME_PARAMS = {
    #          jaw   width  round  upper  tuck  close
    "Ah":     (1.00, 0.10, 0.00, 0.20, 0.00, 0.00),
    "Aa":     (0.80, 0.50, 0.00, 0.30, 0.00, 0.00),
    "Eh":     (0.55, 0.45, 0.00, 0.20, 0.00, 0.00),
    "Ee":     (0.25, 0.90, 0.00, 0.15, 0.00, 0.00),
    "Ih":     (0.35, 0.60, 0.00, 0.10, 0.00, 0.00),
    "Oh":     (0.60, -0.30, 0.70, 0.00, 0.00, 0.00),
    "Uh":     (0.50, 0.00, 0.10, 0.05, 0.00, 0.00),
    "U":      (0.20, -0.60, 1.00, 0.00, 0.00, 0.00),
    "Eu":     (0.35, -0.40, 0.80, 0.00, 0.00, 0.00),
    "Schwa":  (0.35, 0.10, 0.00, 0.05, 0.00, 0.00),
    "R":      (0.25, -0.30, 0.55, 0.10, 0.00, 0.00),
    "S":      (0.10, 0.50, 0.00, 0.15, 0.00, 0.00),
    "ShChZh": (0.15, -0.20, 0.70, 0.30, 0.00, 0.00),
    "Th":     (0.20, 0.30, 0.00, 0.10, 0.00, 0.00),
    "JY":     (0.15, 0.60, 0.00, 0.10, 0.00, 0.00),
    "LNTD":   (0.25, 0.20, 0.00, 0.05, 0.00, 0.00),
    "GK":     (0.30, 0.15, 0.00, 0.00, 0.00, 0.00),
    "MBP":    (0.00, 0.05, 0.00, 0.00, 0.00, 1.00),
    "FV":     (0.10, 0.20, 0.00, 0.25, 1.00, 0.00),
    "WA_PEDAL": (0.15, -0.70, 1.00, 0.00, 0.00, 0.00),
}
assert tuple(VISEME_PARAMS) == VISEMES
COARTIC_PARAMS = {   # co-articulation controls add a little of the lip/jaw action they name
    "tongue_LNTD": (0.05, 0, 0, 0, 0, 0), "tongue_GK": (0.05, 0, 0, 0, 0, 0),
    "tongue_Th": (0.05, 0, 0, 0, 0, 0), "lips_MMM": (0, 0, 0, 0, 0, 0.5),
    "lips_FFF": (0, 0, 0, 0, 0.5, 0), "lips_WA_PEDAL": (0, -0.3, 0.4, 0, 0, 0),
    "lips_YA_PEDAL": (0, 0.3, 0, 0, 0, 0), "lips_flare": (0, -0.1, 0.3, 0.1, 0, 0),
    "jaw_clench": (-0.1, 0, 0, 0, 0, 0),
}
assert tuple(COARTIC_PARAMS) == COARTIC


@lru_cache(maxsize=1)
def neutral() -> np.ndarray:
    """(38, 2) neutral average lower face."""
    a = np.linspace(0.05 * np.pi, 0.95 * np.pi, 9)                # jaw: U-shaped arc, chin at 4
    jaw = np.stack([-0.9 * np.cos(a), -0.25 - 0.55 * np.sin(a)], axis=1)   # right side (x<0) first
    nose = [(0.0, 1.05), (0.0, 0.9), (0.0, 0.75), (0.0, 0.6),       # bridge to tip
            (-0.18, 0.42), (-0.09, 0.38), (0.0, 0.36), (0.09, 0.38), (0.18, 0.42)]
    ang = np.linspace(np.pi, 0, 7)                                   # upper outer lip r->l
    upper = [(0.25 * np.cos(a), 0.10 * np.sin(a) + 0.01) for a in ang[:-1]]
    angl = np.linspace(0, -np.pi, 7)                                 # lower outer lip l->r
    lower = [(0.25 * np.cos(a), 0.11 * np.sin(a) - 0.01) for a in angl[:-1]]
    outer = upper + lower                                            # 12 points: 18..29
    inner = [(-0.17, 0.0), (-0.08, 0.02), (0.0, 0.025), (0.08, 0.02),
             (0.17, 0.0), (0.08, -0.02), (0.0, -0.025), (-0.08, -0.02)]
    out = np.vstack([jaw, np.array(nose), np.array(outer), np.array(inner)])
    assert out.shape == (N_LANDMARKS, 2)
    return out


def _is_lower(i: int) -> bool:
    """Landmarks that move with the jaw: jaw outline, lower outer and lower inner lip."""
    return i <= 8 or 25 <= i <= 29 or 35 <= i <= 37 or i in (18, 24, 30, 34)


@lru_cache(maxsize=1)
def param_basis() -> np.ndarray:
    """(6, 38, 2) displacement per unit of each articulatory parameter."""
    b = np.zeros((len(PARAMS), N_LANDMARKS, 2))
    nb = neutral()
    lips = range(18, 38)
    for i in range(N_LANDMARKS):
        x, y = nb[i]
        lower = _is_lower(i)
        corner = i in (18, 24, 30, 34)
        if i <= 8:                                     # jaw line drops, chin most
            b[0, i, 1] = -0.25 * (1 - abs(x) / 1.0) ** 0.5
        elif i in lips and lower:
            b[0, i, 1] = -0.22 * (0.5 if corner else 1.0)
        if i in lips:
            b[1, i, 0] = 0.12 * x / 0.25               # width: corners move out
            b[2, i, 0] = -0.10 * x / 0.25              # rounding: narrower ...
            b[2, i, 1] = (0.03 if y > 0 else -0.03) * (0 if corner else 1)   # ... and rounder
            if not lower:
                b[3, i, 1] = 0.05 * (0 if corner else 1)   # upper lip raise
            if lower and not corner:
                b[4, i, 1] = 0.06                      # lower lip tucked up under the teeth
            if not corner:                             # closure: inner lips meet, outer press
                b[5, i, 1] = -y * (1.0 if i >= 30 else 0.4)
    return b


@lru_cache(maxsize=1)
def _rig_param_matrix() -> np.ndarray:
    m = np.zeros((N_VISEMES + len(COARTIC), len(PARAMS)))
    for i, v in enumerate(VISEMES):
        m[i] = VISEME_PARAMS[v]
    for j, c in enumerate(COARTIC):
        m[N_VISEMES + j] = COARTIC_PARAMS[c]
    return m


def rig_to_params(dense: np.ndarray) -> np.ndarray:
    """(T, 31) rig frames -> (T, 6) articulatory parameters (JA scales jaw, LI scales lips)."""
    d = np.asarray(dense, np.float64)
    p = d[:, :N_VISEMES + len(COARTIC)] @ _rig_param_matrix()
    ja = d[:, CHANNEL_INDEX["JA"]]
    li = d[:, CHANNEL_INDEX["LI"]]
    p[:, 0] *= 0.5 + ja                 # JA 0.5 = neutral; 1 = wide-open delivery, 0 = mumbled
    p[:, 1:5] *= (0.5 + li)[:, None]
    p[:, 5] = np.clip(p[:, 5], 0, 1)    # closure is contact, not style
    return p


def rig_to_landmarks(dense: np.ndarray) -> np.ndarray:
    """(T, 31) rig frames -> (T, 76) float32 landmark displacements from the neutral face."""
    p = rig_to_params(dense)
    disp = p @ param_basis().reshape(len(PARAMS), N_COORDS)
    return disp.astype(np.float32)


def absolute(disp: np.ndarray) -> np.ndarray:
    """Displacements (..., 76) -> absolute landmark positions (..., 38, 2)."""
    d = np.asarray(disp).reshape(*np.shape(disp)[:-1], N_LANDMARKS, 2)
    return neutral() + d
