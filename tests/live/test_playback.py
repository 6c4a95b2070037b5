"""``replay --live``'s playback of a recorded file, without the replay around it."""
from __future__ import annotations

import threading
from pathlib import Path

from remp_robot.session.feed import live_feed
from remp_robot.session.playback import Playback
from tests.live.client import collect

SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1" / "session.mcap"
COLOUR_IMAGES = 7  # one a look in the sample session


def test_a_viewer_that_subscribes_late_still_gets_the_first_message_of_every_channel():
    # each channel of the file is advertised before anything is played, and playing waits
    # for the viewer: so even the first colour image (the file's 10th message, written just
    # after its channel) reaches a viewer that connects a second after the command started
    with live_feed("127.0.0.1:0") as feed:
        url = feed.server.url
        with Playback(feed.context, SAMPLE, speed=20.0, wait_viewer_s=30.0) as playing:
            box = {}
            viewer = threading.Timer(1.0, lambda: box.update(got=collect(url, ["/camera/color"], want=COLOUR_IMAGES,
                                                                         timeout_s=30)))
            viewer.start()
            viewer.join(40)
            assert playing.wait(30)
    assert playing.watched and playing.sent == playing.total > 300
    colour = box["got"]["messages"]["/camera/color"]
    assert len(colour) == COLOUR_IMAGES
    assert [t for t, _, _ in colour] == sorted(t for t, _, _ in colour)  # the recorded stamps, in order


def test_without_a_viewer_it_plays_after_the_wait(caplog):
    with live_feed("127.0.0.1:0") as feed:
        with Playback(feed.context, SAMPLE, speed=50.0, wait_viewer_s=0.3) as playing:
            assert playing.wait(30)
    assert playing.watched is False and playing.sent == playing.total
    assert "no viewer subscribed within" in caplog.text
