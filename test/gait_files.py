"""Writers of small synthetic gait files for the tests: C3D (angles, events, force platforms),
OpenSim storage text and ExternalLoads xml, and force curves with known threshold crossings."""

from __future__ import annotations

import numpy as np
import pytest

PIG = ["LHipAngles", "LKneeAngles", "LAnkleAngles", "RHipAngles", "RKneeAngles", "RAnkleAngles"]


def write_c3d(path, rec, *, labels=None, prefix="Sub01:", events=True, markers=True, plates=None,
              analog_ratio=10):
    """A Plug-in Gait-like C3D of a recording (angles component X, pelvis markers in mm, events)
    and, optionally, type-2 force platforms.

    ``plates``: list of vertical forces (N, loading +), each of ``rec.n_samples * analog_ratio``
    analog frames; written as Fz channels of the force on the plate (negative while loaded).
    """
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    labels = labels or PIG
    names = [prefix + lb for lb in labels]
    n = rec.n_samples
    rate = round(1.0 / float(np.median(np.diff(rec.time_s))), 6)
    pts = np.zeros((4, len(names) + (4 if markers else 0), n))
    for j in range(len(labels)):
        pts[0, j] = rec.angles_deg[:, j]
        pts[1, j] = 3.0  # frontal-plane component: must be ignored
    if markers:
        names += [prefix + m for m in ("LASI", "RASI", "LPSI", "RPSI")]
        for k in range(4):
            pts[0, len(labels) + k] = 1000 * rec.pelvis_x_m + (k - 1.5) * 50
            pts[2, len(labels) + k] = 1000 * rec.pelvis_y_m + (10 if k < 2 else -10)
    pts[3] = 1.0
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["data"]["points"] = pts
    if events:
        r, l = rec.events_s["r_hs"], rec.events_s["l_hs"]
        ctx = ["Right"] * len(r) + ["Left"] * len(l) + ["General"]
        lab = ["Foot Strike"] * (len(r) + len(l)) + ["Event"]
        times = np.concatenate([r, l, [0.5]])
        c.add_parameter("EVENT", "CONTEXTS", ctx)
        c.add_parameter("EVENT", "LABELS", lab)
        c.add_parameter("EVENT", "TIMES", np.vstack([np.zeros_like(times), times]))
        c.add_parameter("EVENT", "USED", [len(times)])
    if plates:
        n_a = n * analog_ratio
        an = np.zeros((1, 6 * len(plates), n_a))
        an_labels, corners, channel = [], [], []
        for k, fz in enumerate(plates):
            assert fz.shape == (n_a,)
            an[0, 6 * k + 2] = -fz  # the force on the plate points down
            an_labels += [f"{q}{k + 1}" for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]
            x0 = 600.0 * k
            corners.append([[x0 + 500, 0, 0], [x0, 0, 0], [x0, 500, 0], [x0 + 500, 500, 0]])
            channel.append(np.arange(6 * k + 1, 6 * k + 7))
        a = c["parameters"]["ANALOG"]
        a["RATE"]["value"] = [rate * analog_ratio]
        a["LABELS"]["value"] = tuple(an_labels)
        a["UNITS"]["value"] = tuple(["N", "N", "N", "Nmm", "Nmm", "Nmm"] * len(plates))
        a["SCALE"]["value"] = [1.0] * an.shape[1]
        a["OFFSET"]["value"] = [0] * an.shape[1]
        a["GEN_SCALE"]["value"] = [1.0]
        c["data"]["analogs"] = an
        fp = c["parameters"]["FORCE_PLATFORM"]
        fp["USED"]["value"] = [len(plates)]
        fp["TYPE"]["value"] = [2] * len(plates)
        fp["ZERO"]["value"] = [1, 0]
        fp["CORNERS"]["value"] = np.array(corners, dtype=float).transpose(2, 1, 0)
        fp["ORIGIN"]["value"] = np.tile(np.array([[0.0], [0.0], [-40.0]]), (1, len(plates)))
        fp["CHANNEL"]["value"] = np.array(channel).T
        fp["CAL_MATRIX"]["value"] = np.zeros((6, 6, len(plates)))
    c.write(str(path))


def write_storage(path, labels, columns, *, name="forces", in_degrees="yes"):
    """An OpenSim storage text file: header, ``endheader``, a tab-separated label row, rows."""
    data = np.column_stack(columns)
    with open(path, "w") as f:
        f.write(f"{name}\nversion=1\nnRows={data.shape[0]}\nnColumns={data.shape[1]}\n"
                f"inDegrees={in_degrees}\nendheader\n")
        f.write("\t".join(labels) + "\n")
        for row in data:
            f.write("\t".join(repr(float(v)) for v in row) + "\n")
    return path


def write_external_loads(path, forces, datafile="forces.mot"):
    """An ExternalLoads xml; ``forces``: (name, applied_to_body, force_identifier[, expressed_in])."""
    objs = []
    for f in forces:
        name, body, ident = f[:3]
        expressed = f[3] if len(f) > 3 else "ground"
        objs.append(f"""			<ExternalForce name="{name}">
				<isDisabled>false</isDisabled>
				<applied_to_body>{body}</applied_to_body>
				<force_expressed_in_body>{expressed}</force_expressed_in_body>
				<point_expressed_in_body>ground</point_expressed_in_body>
				<force_identifier>{ident}</force_identifier>
				<point_identifier>{ident[:-1]}p</point_identifier>
			</ExternalForce>""")
    path.write_text('<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="30000">\n'
                    '	<ExternalLoads name="GRF">\n		<objects>\n' + "\n".join(objs)
                    + f"\n		</objects>\n		<datafile>{datafile}</datafile>\n	</ExternalLoads>\n"
                    "</OpenSimDocument>\n")
    return path


def trapezoid(t, on, off, *, rise_s=0.2, peak=800.0):
    """A contact: 0 N, a linear rise over ``rise_s`` from ``on``, ``peak`` N, a linear fall over
    ``rise_s`` ending at ``off``. It crosses ``thr`` N at ``on + rise_s thr / peak`` and
    ``off - rise_s thr / peak`` (5 ms in for 20 N with the defaults), where the force is linear
    between the samples around the crossing at 500 Hz or more: linear interpolation is exact."""
    up = np.clip((t - on) / rise_s, 0.0, 1.0)
    down = np.clip((off - t) / rise_s, 0.0, 1.0)
    return peak * np.minimum(up, down)
