"""HandKinematics: forward kinematics of the whole hand (24 joint angles) with
the modified Denavit-Hartenberg chains of Chen Chen et al. (2013), Section 4.1,
Tables 7 and 8.

Chains
------
Every link transform is Craig's modified D-H primitive

    ^{j-1}T_j = Rot_x(alpha_{j-1}) Trans_x(a_{j-1}) Rot_z(theta_j) Trans_z(d_j)

composed symbolically in CasADi (:func:`mdh`). Nothing of the paper's
expanded matrices (eqs. 8-9, Appendix A, which are garbled in print) is
used.

Long fingers f = index, middle, ring, little (Table 7; L0 metacarpal, L1
proximal, L2 middle phalanx; the tip ^5T_6 = Trans_x(L3), L3 the distal
phalanx)::

    j   alpha_{j-1}  a_{j-1}  d_j  theta_j
    1    +pi/2        0        0    f_cmc      (CMC flexion/extension)
    2    -pi/2        L0       0    f_mcp_abd  (MCP abduction/adduction)
    3    +pi/2        0        0    f_mcp      (MCP flexion/extension)
    4     0           L1       0    f_pip
    5     0           L2       0    f_dip
    tip               L3 along x5

Thumb (Table 8; L00 metacarpal, L10 proximal, tip Trans_x(L20) distal)::

    1     0           0        0    thumb_tmc_abd
    2    +pi/2        0        0    thumb_tmc   (TMC flexion/extension)
    3     0           L00      0    thumb_mcp
    4     0           L10      0    thumb_ip
    tip               L20 along x4

Frames and signs
----------------
Hand frame R0 (right hand): origin at the CMC joint of the middle finger
(base of the third metacarpal), x distal along the third metacarpal, y
radial (towards the thumb), z dorsal (back of the hand). All angles zero is
the flat hand with straight digits along the x axis of their base frames.
With Table 7 the CMC and flexion axes are -y of the finger base frame, so
a positive angle moves the finger dorsally: **flexion is negative** (the
convention of the paper, Section 6, and of FingerDynamics). Abduction is a
rotation about z of the finger base frame (positive = towards the radial
side, i.e. towards the thumb); it is symmetric in Table 6, so the sign only
matters for the grasp relations (taken as printed).

Base transforms ^0T_{0i} (the fan-out, not given numerically in the paper)
are ``Trans(x, y, z) Rot_z(yaw) Rot_y(pitch) Rot_x(roll)`` with six
parameters per digit (:func:`default_parameters` states every default and
its source).

Static ranges (Table 6, Cobos et al.) are the FMI min/max of the 24 inputs
(:func:`static_ranges`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..anthropometry import din33402, garrett_finger_length, garrett_hand, habib_kamal_phalanges
from ..data import read_table
from ..model import Model
from ..errors import UnknownParameterError

__all__ = ["build", "mdh", "rot_x", "rot_z", "rot_y", "trans", "base_transform", "DIGITS", "FINGERS",
           "FINGER_JOINTS", "THUMB_JOINTS", "joint_names", "JOINT_NAMES", "static_ranges",
           "static_ranges_deg", "default_parameters", "parameter_info", "PARAMETER_NAMES",
           "mdh_table", "digit_frames", "fk_function", "frames_function", "parse_hand",
           "BUCHHOLZ_1992", "HandParameterError", "fk", "parameter_names", "metacarpal_coefficient",
           "BUCHHOLZ_1992_MCP_AXIAL", "BUCHHOLZ_1992_THUMB_CMC_AXIAL", "BUCHHOLZ_1992_VERIFIED",
           "PREVIOUS_PROXIMAL_1992", "reach_effect"]

DIGITS = ("thumb", "index", "middle", "ring", "little")
FINGERS = ("index", "middle", "ring", "little")
FINGER_JOINTS = ("cmc", "mcp_abd", "mcp", "pip", "dip")
THUMB_JOINTS = ("tmc_abd", "tmc", "mcp", "ip")


class HandParameterError(UnknownParameterError):
    """An unknown parameter name or hand was given to the hand-kinematics builder."""


def joint_names(digit):
    """Input names of one digit, proximal to distal (e.g. ``index_cmc ... index_dip``)."""
    joints = THUMB_JOINTS if digit == "thumb" else FINGER_JOINTS
    return tuple(f"{digit}_{j}" for j in joints)


#: the 24 inputs in declaration order: index, middle, ring, little, then thumb
JOINT_NAMES = tuple(n for d in FINGERS + ("thumb",) for n in joint_names(d))

# ---------------------------------------------------------------- primitives


def rot_x(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0, 0), ca.horzcat(0, c, -s, 0),
                      ca.horzcat(0, s, c, 0), ca.horzcat(0, 0, 0, 1))


def rot_y(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s, 0), ca.horzcat(0, 1, 0, 0),
                      ca.horzcat(-s, 0, c, 0), ca.horzcat(0, 0, 0, 1))


def rot_z(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0, 0), ca.horzcat(s, c, 0, 0),
                      ca.horzcat(0, 0, 1, 0), ca.horzcat(0, 0, 0, 1))


def trans(x, y, z):
    return ca.vertcat(ca.horzcat(1, 0, 0, x), ca.horzcat(0, 1, 0, y),
                      ca.horzcat(0, 0, 1, z), ca.horzcat(0, 0, 0, 1))


def mdh(alpha, a, theta, d):
    """Craig's modified D-H link transform Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)."""
    return ca.mtimes([rot_x(alpha), trans(a, 0, 0), rot_z(theta), trans(0, 0, d)])


def base_transform(x, y, z, yaw, pitch, roll):
    """Base (fan-out) transform of a digit: Trans(x, y, z) Rot_z(yaw) Rot_y(pitch) Rot_x(roll)."""
    return ca.mtimes([trans(x, y, z), rot_z(yaw), rot_y(pitch), rot_x(roll)])


def mdh_table(digit, p, q):
    """Rows ``(alpha_{j-1}, a_{j-1}, theta_j, d_j)`` of Table 7 (fingers) or Table 8 (thumb).

    ``p`` maps parameter names to symbols or numbers, ``q`` the joint names
    of this digit to angles. The tip transform is ``Trans_x(L_dist)``.
    """
    pi2 = math.pi / 2
    if digit == "thumb":
        return [(0.0, 0.0, q["thumb_tmc_abd"], 0.0),
                (pi2, 0.0, q["thumb_tmc"], 0.0),
                (0.0, p["thumb_L_meta"], q["thumb_mcp"], 0.0),
                (0.0, p["thumb_L_prox"], q["thumb_ip"], 0.0)]
    f = digit
    return [(pi2, 0.0, q[f + "_cmc"], 0.0),
            (-pi2, p[f + "_L_meta"], q[f + "_mcp_abd"], 0.0),
            (pi2, 0.0, q[f + "_mcp"], 0.0),
            (0.0, p[f + "_L_prox"], q[f + "_pip"], 0.0),
            (0.0, p[f + "_L_mid"], q[f + "_dip"], 0.0)]


def digit_frames(digit, p, q):
    """Frames of one digit in the hand frame R0.

    Returns the list ``[T_base, T_1, ..., T_n, T_tip]`` of 4x4 CasADi
    matrices (``T_j`` = ^0T_base ^0T_1 ... ^{j-1}T_j).
    """
    T = base_transform(*(p[f"{digit}_base_{k}"] for k in ("x", "y", "z", "yaw", "pitch", "roll")))
    frames = [T]
    for alpha, a, theta, d in mdh_table(digit, p, q):
        T = ca.mtimes(T, mdh(alpha, a, theta, d))
        frames.append(T)
    frames.append(ca.mtimes(T, trans(p[f"{digit}_L_dist"], 0, 0)))
    return frames


# ------------------------------------------------------------ static ranges


def static_ranges_deg(abduction="symmetric"):
    """Table 6 (Cobos et al.) as joint ranges ``name -> (min, max)`` in degrees.

    Reading of the table (flexion negative):

    * flexion/extension: ``[-flexion, +extension]`` taking the outer end of a
      printed range ("80-90" -> 90, "30-40" -> 40), as FingerDynamics does;
    * abduction/adduction: the single printed value is read as the total
      range, split symmetrically about the neutral posture (index MCP 60 ->
      [-30, +30]; thumb TMC "45-60" -> 60 -> [-30, +30]). With
      ``abduction='each_side'`` the value is taken on each side instead.
    * Table 6 also lists 5 deg of abduction at the thumb MCP and IP; the
      Table 8 chain has no such joints, so they are not used.
    """
    rows = {(r["digit"], r["joint"]): r for r in read_table("static_rom_deg")}
    half = {"symmetric": 0.5, "each_side": 1.0}[abduction]

    def fe(d, j):
        r = rows[(d, j)]
        return (-max(r["flexion_min"], r["flexion_max"]), max(r["extension_min"], r["extension_max"]))

    def ab(d, j):
        r = rows[(d, j)]
        w = half * max(r["abd_add_min"], r["abd_add_max"])
        return (-w, w)

    out = {}
    for f in FINGERS:
        out[f + "_cmc"] = fe(f, "cmc")
        out[f + "_mcp_abd"] = ab(f, "mcp")
        out[f + "_mcp"] = fe(f, "mcp")
        out[f + "_pip"] = fe(f, "pip")
        out[f + "_dip"] = fe(f, "dip")
    out["thumb_tmc_abd"] = ab("thumb", "tmc")
    out["thumb_tmc"] = fe("thumb", "tmc")
    out["thumb_mcp"] = fe("thumb", "mcp")
    out["thumb_ip"] = fe("thumb", "ip")
    return {n: out[n] for n in JOINT_NAMES}


def static_ranges(abduction="symmetric"):
    """Table 6 ranges in radians, ``name -> (min, max)`` (see :func:`static_ranges_deg`)."""
    return {n: (math.radians(lo), math.radians(hi)) for n, (lo, hi) in static_ranges_deg(abduction).items()}


# --------------------------------------------------------------- parameters

#: Segment-length coefficients attributed to Buchholz, Armstrong and Goldstein
#: (1992), "Anthropometric data for describing the kinematics of the human
#: hand", Ergonomics 35(3):261-273: segment length as a fraction of hand
#: length (distal wrist crease to the tip of the middle finger), joint centre
#: to joint centre (distal: to the tip); per digit (metacarpal, proximal,
#: [middle], distal).
#:
#: UNVERIFIED against the original table: the paper itself (its table number
#: and page included) could not be consulted. The values are those that public
#: hand models citing the paper agree on (an AnyBody-derived hand model's
#: segment-length table for every digit; the hand model of Sancho-Bru et al.
#: for the thumb, middle and distal phalanges). Corrected in issue 14: the
#: proximal phalanges were 0.265/0.277/0.259/0.206, which are not Buchholz's
#: coefficients but An et al. (1979) proximal/middle ratios applied to
#: Buchholz's middle phalanges (e.g. index 2.39/1.29 x 0.143 = 0.265; see
#: :data:`PREVIOUS_PROXIMAL_1992`). For the four fingers the first value is
#: Buchholz's "metacarpal" segment measured from the WRIST joint centre to
#: the MCP, not the CMC-to-MCP length this model needs (see
#: :func:`metacarpal_coefficient`); for the thumb it is the CMC-to-MCP
#: metacarpal.
BUCHHOLZ_1992 = {
    "thumb": (0.251, 0.196, 0.158),
    "index": (0.463, 0.245, 0.143, 0.097),
    "middle": (0.446, 0.266, 0.170, 0.108),
    "ring": (0.421, 0.244, 0.165, 0.107),
    "little": (0.414, 0.204, 0.117, 0.093),
}

#: the proximal-phalanx coefficients used before issue 14 (An et al. 1979 ratios x Buchholz middle
#: phalanx), kept only to report the effect of the correction
PREVIOUS_PROXIMAL_1992 = {"index": 0.265, "middle": 0.277, "ring": 0.259, "little": 0.206}

#: Axial position of each finger's MCP joint from the distal wrist crease, as a
#: fraction of hand length, attributed to Buchholz et al. (1992) (UNVERIFIED
#: against the paper, as above; public models agree on these numbers), and of
#: the thumb CMC joint (0.073).
BUCHHOLZ_1992_MCP_AXIAL = {"index": 0.447, "middle": 0.446, "ring": 0.409, "little": 0.368}
BUCHHOLZ_1992_THUMB_CMC_AXIAL = 0.073

#: every coefficient above is unverified against the original table
BUCHHOLZ_1992_VERIFIED = False


def metacarpal_coefficient(digit):
    """CMC-to-MCP length of a digit as a fraction of hand length, and how it is obtained.

    Thumb: Buchholz's metacarpal coefficient 0.251 (unverified). Fingers: not
    a Buchholz coefficient but DERIVED (unverified inputs, an assumption of
    this model, the construction of Sancho-Bru et al.'s hand model): the MCP
    axial position from the wrist crease (:data:`BUCHHOLZ_1992_MCP_AXIAL`)
    minus that of the thumb CMC joint, taken as the line of the finger CMC
    joints (0.073): index 0.374, middle 0.373, ring 0.336, little 0.295.
    Returns ``(coefficient, description)``.
    """
    if digit == "thumb":
        c = BUCHHOLZ_1992["thumb"][0]
        return c, f"Buchholz et al. 1992 thumb metacarpal coefficient {c} (unverified against the paper)"
    c = round(BUCHHOLZ_1992_MCP_AXIAL[digit] - BUCHHOLZ_1992_THUMB_CMC_AXIAL, 12)
    return c, (f"derived coefficient {c:.3f} = MCP axial position {BUCHHOLZ_1992_MCP_AXIAL[digit]} - CMC line "
               f"{BUCHHOLZ_1992_THUMB_CMC_AXIAL} (thumb CMC position; assumption), positions attributed to "
               "Buchholz et al. 1992, unverified against the paper")


#: ray position of each finger relative to the middle finger (radial +)
_RAY = {"index": 1.0, "middle": 0.0, "ring": -1.0, "little": -2.0}
#: CMC (metacarpal base) spacing as a fraction of the MCP (metacarpal head) spacing
CMC_TO_MCP_SPACING = 2.0 / 3.0
#: thumb base, assumptions of this model (see default_parameters)
THUMB_BASE = {"x_HL": -0.05, "y_HL": 0.08, "z_thickness": -0.30,
              "yaw_deg": 40.0, "pitch_deg": 20.0, "roll_deg": -70.0}


def parse_hand(hand=None):
    """``(sex, percentile)`` of a hand given as None, 'M'/'F', ('M', 50) or {'sex', 'percentile'}."""
    if hand is None:
        return ("M", 50.0)
    if isinstance(hand, str):
        sex, pct = hand, 50.0
    elif isinstance(hand, dict):
        sex, pct = hand.get("sex", "M"), hand.get("percentile", 50.0)
    else:
        sex, pct = hand
    sex = {"male": "M", "female": "F", "m": "M", "f": "F"}.get(str(sex).lower(), sex)
    if sex not in ("M", "F"):
        raise HandParameterError.of(sex, ("M", "F"), kind="hand sex")
    return (sex, float(pct))


def _default_values(hand=None, phalanges="habib_kamal"):
    """name -> (value SI, description with source)."""
    sex, pct = parse_hand(hand)
    if phalanges not in ("habib_kamal", "buchholz"):
        raise HandParameterError.of(phalanges, ("habib_kamal", "buchholz"), kind="phalanges source")
    # percentile scaling: DIN 33402-2 total hand length ratio to the 50th percentile
    s = din33402("total hand length", "hand", sex, pct) / din33402("total hand length", "hand", sex, 50)
    cm = 0.01 * s
    group = ("male" if sex == "M" else "female") + " right"
    HL = habib_kamal_phalanges(sex, "index")["hand_length"]          # cm, Table 3
    breadth = garrett_hand("hand breadth", sex)                       # cm, Table 2
    thickness = garrett_hand("hand thickness", sex)                   # cm, Table 2
    tag = f"{sex} P{pct:g} (x{s:.4f} DIN 33402-2 hand-length scaling)"
    out = {}
    for d in DIGITS:
        B = BUCHHOLZ_1992[d]
        cmeta, how = metacarpal_coefficient(d)
        out[f"{d}_L_meta"] = (cmeta * HL * cm, f"{d} metacarpal length (CMC to MCP): {how}, x Habib-Kamal "
                              f"hand length {HL} cm ({group}), {tag}")
        if d == "thumb":
            if phalanges == "habib_kamal":
                # Table 3 has no thumb: Garrett's crotch-to-tip (Table 1), split in Buchholz's ratio
                ct = garrett_finger_length(sex, "thumb", "crotch_to_tip", "mean")
                fp = B[1] / (B[1] + B[2])
                out["thumb_L_prox"] = (fp * ct * cm, f"thumb proximal phalanx: Garrett crotch-to-tip {ct} cm "
                                       f"(Table 1) x Buchholz ratio {fp:.4f} (unverified), {tag}")
                out["thumb_L_dist"] = ((1 - fp) * ct * cm, f"thumb distal phalanx (IP to tip): Garrett "
                                       f"crotch-to-tip {ct} cm (Table 1) x Buchholz ratio {1 - fp:.4f} (unverified), {tag}")
            else:
                out["thumb_L_prox"] = (B[1] * HL * cm, f"thumb proximal phalanx: Buchholz {B[1]} (unverified) x HL, {tag}")
                out["thumb_L_dist"] = (B[2] * HL * cm, f"thumb distal phalanx: Buchholz {B[2]} (unverified) x HL, {tag}")
        else:
            if phalanges == "habib_kamal":
                hk = habib_kamal_phalanges(sex, d)
                for key, seg in (("L_prox", "proximal"), ("L_mid", "middle"), ("L_dist", "distal")):
                    out[f"{d}_{key}"] = (hk[seg] * cm, f"{d} {seg} phalanx length: Habib and Kamal, Table 3 "
                                         f"({group}) {hk[seg]} cm, {tag}")
            else:
                for key, seg, c in (("L_prox", "proximal", B[1]), ("L_mid", "middle", B[2]),
                                    ("L_dist", "distal", B[3])):
                    out[f"{d}_{key}"] = (c * HL * cm, f"{d} {seg} phalanx: Buchholz {c} (unverified) x HL {HL} cm, {tag}")
    # fan-out of the long fingers: MCP heads spaced breadth/4, CMC bases 2/3 of that
    s_m = breadth / 4.0
    s_c = CMC_TO_MCP_SPACING * s_m
    for f in FINGERS:
        k = _RAY[f]
        L0 = out[f + "_L_meta"][0]
        out[f + "_base_x"] = (0.0, f"{f} CMC joint, x in the hand frame (all CMC joints on the y axis: "
                              "assumption of this model)")
        out[f + "_base_y"] = (k * s_c * cm, f"{f} CMC joint, y (radial): {k:+g} x CMC spacing "
                              f"{CMC_TO_MCP_SPACING:.4g} x breadth/4, Garrett hand breadth {breadth} cm "
                              "(Table 2); representative assumption")
        out[f + "_base_z"] = (0.0, f"{f} CMC joint, z (dorsal): flat palm at rest (assumption)")
        yaw = math.asin(k * (s_m - s_c) * cm / L0)
        out[f + "_base_yaw"] = (yaw, f"{f} metacarpal fan angle about z: asin of the MCP-CMC lateral "
                                f"offset {k:+g} x (1 - {CMC_TO_MCP_SPACING:.4g}) x breadth/4 over the "
                                "metacarpal length, so that the MCP heads are breadth/4 apart")
        out[f + "_base_pitch"] = (0.0, f"{f} base rotation about y (palmar arch at rest): 0 (assumption)")
        out[f + "_base_roll"] = (0.0, f"{f} base rotation about x: 0 (assumption)")
    tb = THUMB_BASE
    out["thumb_base_x"] = (tb["x_HL"] * HL * cm, f"thumb TMC joint, x: {tb['x_HL']} x hand length "
                           "(proximal of the finger CMC line; representative assumption)")
    out["thumb_base_y"] = (s_c * cm + tb["y_HL"] * HL * cm, f"thumb TMC joint, y: index CMC + {tb['y_HL']} x "
                           "hand length (radial of the index base; representative assumption)")
    out["thumb_base_z"] = (tb["z_thickness"] * thickness * cm, f"thumb TMC joint, z: {tb['z_thickness']} x "
                           f"Garrett hand thickness {thickness} cm (palmar; representative assumption)")
    out["thumb_base_yaw"] = (math.radians(tb["yaw_deg"]), f"thumb base yaw about z: {tb['yaw_deg']} deg "
                             "radial (first intermetacarpal angle; representative assumption)")
    out["thumb_base_pitch"] = (math.radians(tb["pitch_deg"]), f"thumb base pitch about y: {tb['pitch_deg']} deg "
                               "palmar (thumb metacarpal anterior to the palm; representative assumption)")
    out["thumb_base_roll"] = (math.radians(tb["roll_deg"]), f"thumb base roll about x: {tb['roll_deg']} deg "
                              "(pronation of the thumb: its flexion plane faces the fingers; "
                              "representative assumption, chosen so that tip-to-tip pinch is reachable)")
    # lengths to 1e-12 m (removes the binary noise of cm -> m, e.g. 0.027999999999999997)
    return {n: ((round(out[n][0], 12) if "_L_" in n or n.endswith(("_x", "_y", "_z")) else out[n][0]), out[n][1])
            for n in parameter_names()}


def parameter_names():
    names = []
    for d in DIGITS:
        segs = ("L_meta", "L_prox", "L_dist") if d == "thumb" else ("L_meta", "L_prox", "L_mid", "L_dist")
        names += [f"{d}_{s}" for s in segs]
        names += [f"{d}_base_{k}" for k in ("x", "y", "z", "yaw", "pitch", "roll")]
    return tuple(names)


PARAMETER_NAMES = parameter_names()


def default_parameters(hand=None, phalanges="habib_kamal"):
    """Default parameter values (SI) for a hand (see :func:`parse_hand`).

    Sources (every number):

    * phalanges of index..little: Habib and Kamal (paper Table 3), right
      hand of the chosen sex. These are surface (crease-to-crease) lengths
      that sum to about Garrett's crotch-to-tip length (Table 1), not joint
      centre distances (the paper says as much in Section 2);
      ``phalanges='buchholz'`` gives the joint-centre lengths of Buchholz et
      al. (1992) instead.
    * thumb phalanges (not in Table 3): Garrett's thumb crotch-to-tip
      (Table 1) split in Buchholz's proximal:distal ratio 0.196:0.158
      (unverified against the paper).
    * metacarpals (CMC to MCP): :func:`metacarpal_coefficient` (thumb:
      Buchholz's 0.251; fingers: derived from Buchholz's MCP positions;
      all unverified against the paper) x the Habib-Kamal hand length of the
      same group (Table 3: 19.29 cm male, 17.60 cm female right).
    * fan-out of the long fingers: metacarpal heads (MCP) breadth/4 apart
      with Garrett's hand breadth (Table 2: 8.96 / 7.71 cm), metacarpal bases
      (CMC) 2/3 of that apart on the y axis of the hand frame; the yaw of
      each metacarpal follows (index +5.9 deg, ring -6.6 deg, little -14.9 deg
      for the male hand); pitch and roll 0 (flat palm). Representative
      assumptions of this model in line with the divergence of metacarpals
      II-V from the carpus; not measured data.
    * thumb base: TMC at (-0.05 HL, index CMC + 0.08 HL, -0.30 x hand
      thickness), oriented yaw 40 deg radial, pitch 20 deg palmar, roll -70
      deg; representative assumptions (the TMC joint lies radial, proximal
      and palmar of the index base; its flexion plane faces the fingers),
      chosen so that the thumb tip reaches the index tip in a pinch.
    * percentiles other than 50: every length scales with the DIN 33402-2
      total hand length ratio (Soriano-Heras et al. 2024, Table 1); angles
      are kept.
    """
    return {n: v for n, (v, _) in _default_values(hand, phalanges).items()}


def parameter_info(hand=None, phalanges="habib_kamal"):
    """``name -> (default value SI, description with the source of the number)``."""
    return _default_values(hand, phalanges)


def _parameter_values(hand, phalanges, params):
    p = default_parameters(hand, phalanges)
    for k, v in (params or {}).items():
        if k not in p:
            raise HandParameterError.of(k, p, where="hand kinematics")
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"hand parameter {k} = {v} is not finite")
        p[k] = v
    return p


# ------------------------------------------------------- CasADi functions


def _symbols():
    q = {n: ca.SX.sym(n) for n in JOINT_NAMES}
    p = {n: ca.SX.sym(n) for n in PARAMETER_NAMES}
    return q, p


def _tips(q, p):
    return {d: digit_frames(d, p, q)[-1][:3, 3] for d in DIGITS}


def fk_function():
    """CasADi Function ``fk(q[24], p[n]) -> tips[15]`` (thumb, index, middle, ring, little; x y z)."""
    q, p = _symbols()
    tips = _tips(q, p)
    return ca.Function("hand_fk", [ca.vertcat(*q.values()), ca.vertcat(*p.values())],
                       [ca.vertcat(*[tips[d] for d in DIGITS])], ["q", "p"], ["tips"])


def frames_function(digit):
    """CasADi Function ``(q[24], p) -> 4 x 4(n+2)`` of the frames of one digit (base, joints, tip)."""
    q, p = _symbols()
    fr = digit_frames(digit, p, q)
    return ca.Function(f"{digit}_frames", [ca.vertcat(*q.values()), ca.vertcat(*p.values())],
                       [ca.horzcat(*fr)], ["q", "p"], ["frames"])


# -------------------------------------------------------------------- model


def build(hand=None, params=None, phalanges="habib_kamal"):
    """The HandKinematics model for a hand (default: male, 50th percentile, right).

    Parameters
    ----------
    hand : None, str, tuple or dict
        ``'M'``/``'F'``, ``('F', 50)``, ``{'sex': 'F', 'percentile': 95}``.
    params : dict, optional
        Overrides of parameter defaults (SI).
    phalanges : {'habib_kamal', 'buchholz'}
        Source of the phalanx lengths (see :func:`default_parameters`).
    """
    sex, pct = parse_hand(hand)
    info = _default_values((sex, pct), phalanges)
    vals = _parameter_values((sex, pct), phalanges, params)
    ranges = static_ranges()
    m = Model("HandKinematics",
              "Forward kinematics of the hand: 24 joint angles -> the five fingertip positions "
              "(modified D-H chains of Chen Chen et al. 2013, Tables 7-8)",
              stop_time=1.0, step_size=1e-2, documentation=__doc__)
    p = {}
    for name in PARAMETER_NAMES:
        v, desc = info[name]
        is_len = "_L_" in name
        is_ang = name.endswith(("yaw", "pitch", "roll"))
        p[name] = m.add_parameter(name, vals[name], "rad" if is_ang else "m", desc,
                                  display_unit="deg" if is_ang else "mm", min=0.0 if is_len else None)
        if is_len:
            m.add_assertion(p[name] > 0, f"{name} must be positive")
    q = {}
    for name in JOINT_NAMES:
        lo, hi = ranges[name]
        digit, joint = name.split("_", 1)
        what = {"cmc": "CMC flexion/extension", "mcp_abd": "MCP abduction/adduction (+ radial)",
                "mcp": "MCP flexion/extension", "pip": "PIP flexion/extension", "dip": "DIP flexion/extension",
                "tmc_abd": "TMC abduction/adduction", "tmc": "TMC flexion/extension",
                "ip": "IP flexion/extension"}[joint]
        sign = "" if "abd" in joint else " (flexion negative)"
        q[name] = m.add_input(name, 0.0, "rad", f"{digit} {what} angle{sign}; Table 6 range "
                              f"[{math.degrees(lo):g}, {math.degrees(hi):g}] deg",
                              display_unit="deg", min=lo, max=hi)
    tips = _tips(q, p)
    for d in DIGITS:
        for i, ax in enumerate("xyz"):
            m.add_output(f"{d}_tip_{ax}", tips[d][i], "m",
                         f"{d} fingertip position, {ax} of the hand frame (x distal, y radial, z dorsal)",
                         display_unit="mm")
    return m.validate()


def fk(q, params):
    """Numeric fingertip positions ``{digit: array(3)}`` for joint angles and parameter dict."""
    f = _fk_cached()
    qv = [q.get(n, 0.0) for n in JOINT_NAMES] if isinstance(q, dict) else list(q)
    pv = [params[n] for n in PARAMETER_NAMES]
    t = np.asarray(f(qv, pv)).ravel()
    return {d: t[3 * i:3 * i + 3] for i, d in enumerate(DIGITS)}


_FK = None


def _fk_cached():
    global _FK
    if _FK is None:
        _FK = fk_function()
    return _FK


def reach_effect(hand=None):
    """The fingertip reach set by the unverified Buchholz coefficients, per digit (mm).

    The largest distance of a tip from its digit's base (CMC / TMC joint) is
    the chain length (metacarpal + phalanges: the triangle inequality, with
    equality at the straight digit, which Table 6 allows). For the hand
    (default male P50) returns per digit: the default chain length and the
    part of it that rests on unverified coefficients (the metacarpal of
    every digit; the thumb's two phalanges are Garrett's crotch-to-tip length
    split in Buchholz's unverified ratio, which shapes the workspace but does
    not change the largest reach), the chain length with ``phalanges='buchholz'`` (corrected
    proximal coefficients) and with the previous proximal coefficients, and
    the chain length if the fingers' metacarpal were (wrongly) Buchholz's
    wrist-to-MCP coefficient.
    """
    sex, pct = parse_hand(hand)
    d0 = default_parameters((sex, pct))
    db = default_parameters((sex, pct), phalanges="buchholz")
    s = din33402("total hand length", "hand", sex, pct) / din33402("total hand length", "hand", sex, 50)
    HL_mm = 10.0 * habib_kamal_phalanges(sex, "index")["hand_length"] * s
    out = {}
    for d in DIGITS:
        segs = ("L_meta", "L_prox", "L_dist") if d == "thumb" else ("L_meta", "L_prox", "L_mid", "L_dist")
        chain = 1e3 * sum(d0[f"{d}_{k}"] for k in segs)
        chain_b = 1e3 * sum(db[f"{d}_{k}"] for k in segs)
        unverified = 1e3 * d0[f"{d}_L_meta"]
        row = {"chain_length_mm": chain, "unverified_part_mm": unverified,
               "unverified_share": unverified / chain, "chain_length_buchholz_phalanges_mm": chain_b}
        if d != "thumb":
            row["chain_length_buchholz_previous_proximal_mm"] = (
                chain_b + HL_mm * (PREVIOUS_PROXIMAL_1992[d] - BUCHHOLZ_1992[d][1]))
            row["chain_length_wrist_metacarpal_mm"] = chain + HL_mm * BUCHHOLZ_1992[d][0] - 1e3 * d0[f"{d}_L_meta"]
        out[d] = row
    return {"hand": f"{sex} P{pct:g}", "hand_length_mm": HL_mm, "digits": out,
            "verified_against_paper": BUCHHOLZ_1992_VERIFIED}
