"""etiso analyze reads the bag once: the start-up's end is measured on the way, and the Welch segments before it
are taken out of the sums after (offline_opt.analysis.analyze.drop_first_segments).  Held here to the pass of
its own that a start-up too loud for the difference gets, on a bag with a known ring (no ROS: rosbags writes it)."""
import numpy as np
import pytest

FS, SECONDS = 1024.0, 200.0

#: the nominal design's fits and design are 13 s on a fast-tier worker that needs them for this alone: make test
#: runs it (the one pass's arithmetic is in the fast tier: tests/analysis/test_startup_transient.py)
pytestmark = pytest.mark.full


@pytest.fixture(scope="module")
def ringing_bag(tmp_path_factory):
    """The platform's motion: white noise, and on x a 0.5 Hz ring 1e4 times louder that decays in 5 s; the
    OmniSens nominal filters (OmniSens alone: the session's nominal_filters fixture also designs BRS-T360, 30 s
    more on a fast-tier worker that no other test of it needs)."""
    import json

    from offline_opt.export.nominal import nominal_filters_document
    from tests.analysis.synthetic_bags import write_blocks_bag

    rng = np.random.default_rng(3)
    t = np.arange(int(SECONDS * FS)) / FS
    motion = rng.standard_normal((t.size, 2)) * [1e-10, 1e-11]
    motion[:, 0] += 1e-6 * np.exp(-t / 5.0) * np.sin(2 * np.pi * 0.5 * t)
    d = tmp_path_factory.mktemp("ringing")
    filters = d / "filters.json"
    filters.write_text(json.dumps(nominal_filters_document("omnisens", FS)))
    bag = d / "bag"
    run = {"config": "omnisens", "filters": str(filters), "fs_hz": FS}
    write_blocks_bag(bag, {"/platform/motion": (("x", "theta"), ("m", "rad"), motion)}, run, fs=FS)
    return bag


def test_the_start_up_taken_out_after_the_pass_is_a_pass_of_its_own(ringing_bag, tmp_path, monkeypatch):
    from offline_opt.analysis import analyze as an

    one = an.analyze(ringing_bag, tmp_path / "one", plot=False)
    measured, _length = an.measured_startup_s(ringing_bag)
    w = one["welch"]
    # the ring outlasts the modes' rule: the start is the first segment from its measured end
    assert measured > 30.0 and measured <= w["discarded_s"] < measured + w["nperseg"] / 2 / FS
    monkeypatch.setattr(an, "MAX_REMOVED_RATIO", 0.0)  # every start-up is analysed again, in a pass of its own
    again = an.analyze(ringing_bag, tmp_path / "again", plot=False)
    assert again["welch"]["discarded_s"] == w["discarded_s"] and again["welch"]["averages"] == w["averages"]
    for key in ("x_measured", "theta_measured"):
        assert np.allclose(one[key], again[key], rtol=1e-9, atol=0), key
    for loop in ("x", "theta"):
        ours, theirs = one["agreement"][loop]["bands"], again["agreement"][loop]["bands"]
        assert [b["band_hz"] for b in ours] == [b["band_hz"] for b in theirs]
        assert [b["db"] for b in ours] == pytest.approx([b["db"] for b in theirs], rel=0, abs=1e-9)
