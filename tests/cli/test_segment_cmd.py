"""The hints `lidarinspect segment` prints after a run."""

from lidarinspect.cli.segment_cmd import ENGINE_HINT_POINTS, _engine_hint


def _summary(**kw):
    return {"engine": "local", "scene": "catenary", "points": ENGINE_HINT_POINTS, "backend": "torch", **kw}


def test_a_large_catenary_survey_on_the_local_engine_gets_the_process_engine_hint():
    hint = _engine_hint(_summary(), cores=2)
    assert hint is not None and "--engine processes" in hint and "2 cores" in hint


def test_no_engine_hint_where_it_would_not_help():
    assert _engine_hint(_summary(points=ENGINE_HINT_POINTS - 1), cores=2) is None  # small: the workers' start weighs
    assert _engine_hint(_summary(engine="processes"), cores=2) is None
    assert _engine_hint(_summary(), cores=1) is None
    assert _engine_hint(_summary(scene="building"), cores=2) is None
    assert _engine_hint(_summary(backend="torch-aot"), cores=2) is None  # measured for eager only
