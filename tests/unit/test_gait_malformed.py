"""Malformed gait files: each raises one GaitDataError naming the file (and the column at fault),
and nothing is written."""
from __future__ import annotations

import numpy as np
import pytest

from exodesign.errors import GaitDataError
from exodesign.gait import load_gait_files

pytestmark = pytest.mark.fast

N = 101
TAU = np.linspace(0.0, 1.0, N)
T_S = 1.1 * TAU
HIP = 10 + 22 * np.cos(2 * np.pi * TAU)                       # deg
KNEE = 32 + 30 * np.cos(2 * np.pi * (TAU - 0.72))           # flexion peak at 72 % (swing)
ANK = 3 + 9 * np.sin(2 * np.pi * TAU)


def csv_text(cols: dict, n=N) -> str:
    names = list(cols)
    rows = [",".join(names)]
    for i in range(n):
        rows.append(",".join(str(cols[c][i]) if not isinstance(cols[c][i], str) else cols[c][i]
                             for c in names))
    return "\n".join(rows) + "\n"


def good_cols():
    return {"time": list(T_S), "hip_flexion_deg": list(HIP), "knee_flexion_deg": list(KNEE),
            "ankle_dorsiflexion_deg": list(ANK)}


def mot_text(header=("version=1", "inDegrees=yes"), labels=None, rows=None) -> str:
    labels = labels or ["time", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    if rows is None:
        rows = [[f"{v:.6f}" for v in r] for r in zip(T_S, HIP, -KNEE, ANK)]
    return "\n".join(["Coordinates", *header, "endheader", "\t".join(labels),
                      *["\t".join(r) for r in rows]]) + "\n"


def _with(col, i, value):
    c = good_cols()
    c[col] = list(c[col])
    c[col][i] = value
    return csv_text(c)


def _renamed(old, new, values=None):
    c = good_cols()
    c = {(new if k == old else k): (values if (k == old and values is not None) else v)
         for k, v in c.items()}
    return csv_text(c)


def _dup(col):
    c = good_cols()
    text = csv_text(c).splitlines()
    head = text[0] + f",{col}"
    body = [ln + f",{ln.split(',')[list(c).index(col)]}" for ln in text[1:]]
    return "\n".join([head, *body]) + "\n"


def _mot_rows(mutate):
    rows = [[f"{v:.6f}" for v in r] for r in zip(T_S, HIP, -KNEE, ANK)]
    mutate(rows)
    return rows


CASES = [
    # id, file name, content, column expected in the message (None: no column), kwargs
    ("empty_csv", "empty.csv", "", None, {}),
    ("header_only_csv", "header_only.csv", "time,hip_flexion_deg,knee_flexion_deg,"
     "ankle_dorsiflexion_deg\n", None, {}),
    ("nan_cell", "nan.csv", _with("knee_flexion_deg", 40, "nan"), "knee_flexion_deg", {}),
    ("inf_cell", "inf.csv", _with("hip_flexion_deg", 3, "inf"), "hip_flexion_deg", {}),
    ("non_numeric_cell", "text_cell.csv", _with("ankle_dorsiflexion_deg", 7, "abc"),
     "ankle_dorsiflexion_deg", {}),
    ("empty_cell", "empty_cell.csv", _with("hip_flexion_deg", 9, ""), "hip_flexion_deg", {}),
    ("time_not_increasing", "time_back.csv", _with("time", 50, "0.2"), "time", {}),
    ("too_few_samples", "short.csv", csv_text(good_cols(), n=12), None, {}),
    ("radians_declared_degrees", "rad_as_deg.csv",
     _renamed("knee_flexion_deg", "knee_flexion_deg", list(np.radians(KNEE))),
     "knee_flexion_deg", {}),
    ("degrees_declared_radians", "deg_as_rad.csv",
     _renamed("hip_flexion_deg", "hip_flexion_rad"), "hip_flexion_rad", {}),
    ("impossible_knee", "knee_200.csv", _with("knee_flexion_deg", 60, "200"),
     "knee_flexion_deg", {}),
    ("impossible_ankle", "ankle_minus_90.csv", _with("ankle_dorsiflexion_deg", 20, "-90"),
     "ankle_dorsiflexion_deg", {}),
    ("missing_column", "no_ankle.csv",
     csv_text({k: v for k, v in good_cols().items() if not k.startswith("ankle")}),
     "ankle_dorsiflexion_deg", {}),
    ("duplicated_column", "dup.csv", _dup("hip_flexion_deg"), "hip_flexion_deg", {}),
    ("deg_and_rad_both_given", "deg_and_rad.csv",
     csv_text({**good_cols(), "knee_flexion_rad": list(np.radians(KNEE))}), "knee_flexion", {}),
    ("unit_not_stated", "bare.csv", _renamed("knee_flexion_deg", "knee_flexion"),
     "knee_flexion", {}),
    ("missing_time_column", "no_time.csv",
     csv_text({k: v for k, v in good_cols().items() if k != "time"}), "time", {}),
    ("percent_given_as_fraction", "percent_frac.csv",
     _renamed("time", "percent", list(TAU)), "percent", {"duration_s": 1.1}),
    ("phase_without_duration", "phase_no_T.csv", _renamed("time", "percent", list(100 * TAU)),
     "phase", {}),
    ("csv_short_row", "short_row.csv",
     "\n".join(ln if i != 30 else ln.rsplit(",", 1)[0]
               for i, ln in enumerate(csv_text(good_cols()).splitlines())) + "\n",
     "ankle_dorsiflexion_deg", {}),
    ("not_utf8", "binary.csv", b"\xff\xfe\x00\x81garbage", None, {}),
    ("mot_no_endheader", "no_endheader.mot", "Coordinates\nversion=1\ninDegrees=yes\n"
     "time\thip_flexion_r\n0\t1\n", None, {"model": "gait2392"}),
    ("mot_missing_knee", "no_knee.mot",
     mot_text(labels=["time", "hip_flexion_r", "knee_angle_l", "ankle_angle_r"]),
     "knee_angle_r", {"model": "gait2392"}),
    ("mot_units_not_stated", "no_indegrees.mot", mot_text(header=("version=1",)),
     "inDegrees", {"model": "gait2392"}),
    ("mot_unreadable_indegrees", "maybe.mot", mot_text(header=("inDegrees=maybe",)),
     "inDegrees", {"model": "gait2392"}),
    ("mot_short_row", "short_row.mot", mot_text(rows=_mot_rows(lambda r: r[5].pop())),
     "ankle_angle_r", {"model": "gait2392"}),
    ("mot_non_numeric", "text.mot",
     mot_text(rows=_mot_rows(lambda r: r[8].__setitem__(1, "n/a"))), "hip_flexion_r",
     {"model": "gait2392"}),
    ("mot_radians_declared_degrees", "rad_in_deg.mot",
     mot_text(rows=[[f"{v:.6f}" for v in r] for r in
                    zip(T_S, np.radians(HIP), -np.radians(KNEE), np.radians(ANK))]),
     "hip_flexion_r", {"model": "gait2392"}),
    ("mot_ambiguous_knee_sign", "which_knee.mot", mot_text(), "knee_angle_r", {}),
    ("mot_duplicated_label", "dup.mot",
     mot_text(labels=["time", "hip_flexion_r", "knee_angle_r", "knee_angle_r"]),
     "knee_angle_r", {"model": "gait2392"}),
    ("mot_time_repeated", "time_repeat.mot",
     mot_text(rows=_mot_rows(lambda r: r[30].__setitem__(0, r[29][0]))), "time",
     {"model": "gait2392"}),
    ("mot_hip_out_of_envelope", "hip_170.mot",
     mot_text(rows=_mot_rows(lambda r: r[10].__setitem__(1, "170"))), "hip_flexion_r",
     {"model": "gait2392"}),
    ("mot_no_data_rows", "labels_only.mot", mot_text(rows=[]), None, {"model": "gait2392"}),
]


def test_the_unmodified_files_load(tmp_path):
    """Control: the good CSV and .mot the cases are made from are accepted."""
    p = tmp_path / "good.csv"
    p.write_text(csv_text(good_cols()))
    gs = load_gait_files(p, gait="walking", height_m=1.75)
    assert gs.n_subjects == 1 and gs.duration_s[0] == pytest.approx(1.1)
    m = tmp_path / "good.mot"
    m.write_text(mot_text())
    gs2 = load_gait_files(m, gait="walking", height_m=1.75, model="gait2392")
    np.testing.assert_allclose(gs2.angles, gs.angles, atol=1e-6)     # same cycle, same result


def test_there_are_at_least_15_distinct_cases():
    assert len({c[0] for c in CASES}) == len(CASES) >= 15


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_file_raises_one_line_error_naming_file_and_column(tmp_path, case):
    _, name, content, column, kwargs = case
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    before = sorted(tmp_path.iterdir())
    with pytest.raises(GaitDataError) as e:
        load_gait_files(p, gait="walking", height_m=1.75, **kwargs)
    msg = str(e.value)
    assert "\n" not in msg
    assert name in msg
    if column is not None:
        assert column in msg
        assert e.value.field is not None and column in e.value.field
    assert sorted(tmp_path.iterdir()) == before          # nothing written


def test_csv_row_with_too_many_cells(tmp_path):
    p = tmp_path / "extra_cell.csv"
    lines = csv_text(good_cols()).splitlines()
    lines[5] += ",99"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(GaitDataError, match="line 6: 5 cells, expected 4") as e:
        load_gait_files(p, gait="walking", height_m=1.75)
    assert "extra_cell.csv" in str(e.value) and "\n" not in str(e.value)
