"""Study 8's reductions (gripdesign.studies.friction) on hand-made frames, whose answers are counted by hand."""

import numpy as np
import pandas as pd
import pytest

from gripdesign.studies.friction import QUICK_GRIDS, best_rho, fingers_overlap, gained_lost, holding_against_mu, max_radius_map


def _frame(held, modes=None, imm=None, hf=None):
    # 2 bases x 2 rhos x 3 radii, in that nesting order
    b, p, r = (a.ravel() for a in np.meshgrid([4.0, 8.0], [1.0, 1.5], [6.0, 8.0, 10.0], indexing="ij"))
    held = np.asarray(held, bool)
    modes = modes if modes is not None else ["link1 + link2 + link3 + link4" if h else "" for h in held]
    n = held.size
    return pd.DataFrame(dict(radius=r, base=b, rho=p, held=held, contact_mode=modes, outcome=np.where(held, "four_point", "failed"),
                             immobilized=np.zeros(n, bool) if imm is None else np.asarray(imm, bool), H_min=np.zeros(n), Hf_min=np.zeros(n) if hf is None else np.asarray(hf, float)))


ZERO = [1, 1, 0, 1, 0, 0, 0, 0, 0, 1, 1, 1]  # (4, 1.0): 6, 8; (4, 1.5): 6; (8, 1.0): none; (8, 1.5): all


def test_max_radius_map_and_best_rho():
    top, n = max_radius_map(_frame(ZERO), [4.0, 8.0], [1.0, 1.5])
    np.testing.assert_array_equal(top, [[8.0, 6.0], [np.nan, 10.0]])
    np.testing.assert_array_equal(n, [[2, 1], [0, 3]])
    rows = best_rho(n, [4.0, 8.0], [1.0, 1.5], 2.0)
    assert rows == [dict(base=4.0, range=4.0, rho_lo=1.0, rho_hi=1.0), dict(base=8.0, range=6.0, rho_lo=1.5, rho_hi=1.5)]
    tie = best_rho(np.array([[2, 2]]), [4.0], [1.0, 1.5], 0.5)
    assert tie == [dict(base=4.0, range=1.0, rho_lo=1.0, rho_hi=1.5)]
    assert best_rho(np.array([[0, 0]]), [4.0], [1.0, 1.5], 0.5)[0]["rho_lo"] is None


def test_gained_lost_and_changed():
    mu = list(ZERO)
    mu[2], mu[6] = 1, 1  # gained: (4, 1.0, 10), (8, 1.0, 6)
    mu[0] = 0  # lost: (4, 1.0, 6)
    base = _frame(ZERO)
    modes = list(_frame(mu).contact_mode)
    modes[9] = "link2 + link4 + palm"  # changed: (8, 1.5, 6)
    c = gained_lost(base, _frame(mu, modes))
    assert (c["gained"], c["lost"], c["changed"], c["held_frictionless"], c["held"], c["points"]) == (2, 1, 1, 6, 7, 12)
    assert [(e["radius"], e["base"], e["rho"]) for e in c["examples"]["gained"]] == [(10.0, 4.0, 1.0), (6.0, 8.0, 1.0)]
    assert c["examples"]["changed"][0]["mode_mu"] == "link2 + link4 + palm"


def test_holding_against_mu():
    imm = [0] * 9 + [1, 1, 1]
    frames = {("s", 0.0): _frame(ZERO, imm=imm, hf=[0] * 9 + [0.1, 0.2, 0.3]), ("s", 0.5): _frame(ZERO[:10] + [0, 1], hf=[0] * 9 + [0.0, 0.0, 0.4])}
    h = holding_against_mu(frames, "s", (0.0, 0.5))
    assert h["points"] == 3
    zero, half = h["per_mu"]
    assert (zero["held"], zero["firm"], zero["Hf_min_median"]) == (3, 3, pytest.approx(0.2))
    assert (half["held"], half["firm"], half["Hf_min_median"]) == (2, 1, pytest.approx(0.2))  # median of 0.0 and 0.4


def test_fingers_overlap_is_the_links_distance():
    up = (np.pi / 2, 0.0, np.pi / 2, 0.0)  # both fingers straight up: the links are b_r apart
    assert not fingers_overlap(up, 6.0) and not fingers_overlap(up, 1.01)
    assert fingers_overlap(up, 0.99)  # closer than 2 t = 1
    # the left finger leaning far right (th1 = 2.8 rad: pointing right, J1 at x = -3) crosses the right one
    assert fingers_overlap((np.pi - 0.3, 0.0, np.pi / 2, 0.0), 6.0)


@pytest.mark.deep
def test_study8_quick_writes_its_files(tmp_path):
    from gripdesign.studies.friction import study8

    files, rows = study8(tmp_path, QUICK_GRIDS)
    assert all(f.exists() for f in files) and len(rows) == 4 * 16
    assert {f.name for f in files} >= {"friction_max_radius.png", "friction_pad_map.png", "study8_friction.json"}
