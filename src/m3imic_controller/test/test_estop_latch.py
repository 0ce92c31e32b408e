"""The E-stop latch file: what a restarted policy node re-engages."""

from m3imic_controller.estop_latch import EstopLatch


def test_sources_survive_a_new_latch_object_and_release_removes_the_file(tmp_path):
    path = tmp_path / "sub" / "estop.json"
    assert EstopLatch(path).load() == ([], "")
    EstopLatch(path).save(["topic", "service"])
    sources, note = EstopLatch(path).load()  # a new node process reads it back
    assert sources == ["service", "topic"] and "latched" in note
    EstopLatch(path).save(["service"])
    assert EstopLatch(path).load()[0] == ["service"]
    EstopLatch(path).save([])
    assert not path.exists() and EstopLatch(path).load() == ([], "")


def test_an_unreadable_latch_holds_the_estop(tmp_path):
    path = tmp_path / "estop.json"
    for content in ("{broken", '{"sources": []}', '{"sources": "topic"}', "[]"):
        path.write_text(content)
        sources, note = EstopLatch(path).load()
        assert sources == ["service"] and "unreadable" in note, content
