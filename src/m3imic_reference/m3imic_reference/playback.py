"""Playback of one clip or a playlist at 50 fps, driven by node time.

Nothing here reads a clock: every method takes ``now`` (seconds of the node
clock, simulation time under ``use_sim_time``). The current frame is
``anchor + round((now - t_anchor) * 50)``, as docs/interfaces.md asks, so a
lockstep simulation replays identically.

Two counters, on purpose:

* the *timeline position* says which clip frame is shown; pause freezes it,
  seek moves it, loop and playlist continue it into the next pass;
* the *stream index* (published as ``frame_index``) is
  ``round((now - t_first_start) * 50)``: it only grows, one per 50 fps
  frame of node time, also while paused (the held frame is republished with
  new indices), so a consumer sees a gap when a message was dropped and an
  equal index when a frame was repeated.

A *pass* is one play-through of one clip of the playlist. Every pass has
its own planar alignment: the first pass is aligned to the robot when the
play starts, each later pass continues where the previous pass ended (its
first root pose is put on the previous pass's last aligned root pose), so a
looped walk keeps walking forward instead of jumping back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from m3imic_core.velocities import root_twist
from m3imic_reference import windows
from m3imic_reference.alignment import (
    G1_FORWARD,
    IDENTITY,
    PlanarAlignment,
    RobotPose,
    align_pose,
    heading,
)


class PlayState(str, Enum):
    WAITING = "WAITING"  # not started yet: nothing is published
    PLAYING = "PLAYING"
    PAUSED = "PAUSED"  # the current frame is held
    FINISHED = "FINISHED"  # once mode past the end: the last frame is held


@dataclass(frozen=True)
class Cursor:
    """One frame of the timeline: which clip, which of its frames, which pass."""

    clip: int  # index into the playlist
    frame: int  # frame of that clip (50 fps)
    pass_index: int  # passes played before this one in the current run


class Playback:
    """The play/pause/seek state machine over a playlist of clip lengths (frames)."""

    def __init__(self, lengths: Sequence[int], loop: bool, fps: float = windows.STREAM_FPS) -> None:
        if not lengths or min(lengths) < 1:
            raise ValueError(f"every clip needs at least one frame, got lengths {list(lengths)}")
        self.lengths = [int(n) for n in lengths]
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)]).astype(
            np.int64
        )  # per clip, in one cycle
        self.cycle = int(self.starts[-1])
        self.loop = bool(loop)
        self.fps = float(fps)
        self.state = PlayState.WAITING
        self._anchor_pos = 0  # timeline position at _anchor_t
        self._anchor_t = 0.0
        self._t_first: float | None = None  # time of the first start (stream index 0)
        self._last_pos = 0
        self._last_index = -1

    # ---------------------------------------------------------- timeline
    def _frames_since(self, now: float) -> int:
        return int(math.floor((now - self._anchor_t) * self.fps + 0.5))

    def position(self, now: float) -> int:
        """Timeline position (frames) at ``now``; moves the state to FINISHED at the end of a once play."""
        if self.state is PlayState.PLAYING:
            pos = self._anchor_pos + max(0, self._frames_since(now))
            if not self.loop and pos >= self.cycle - 1:
                pos = self.cycle - 1
                self.state = PlayState.FINISHED
                self._anchor_pos, self._anchor_t = pos, now
        else:
            pos = self._anchor_pos
        self._last_pos = pos
        return pos

    def locate(self, pos: int) -> Cursor:
        """The clip, frame and pass of timeline position ``pos`` (clamped to the end when not looping)."""
        if not self.loop:
            pos = min(max(pos, 0), self.cycle - 1)
        cycle, r = divmod(int(pos), self.cycle)
        clip = int(np.searchsorted(self.starts, r, side="right") - 1)
        return Cursor(
            clip=clip, frame=int(r - self.starts[clip]), pass_index=cycle * len(self.lengths) + clip
        )

    def window(self, now: float, offsets: np.ndarray = windows.OFFSETS) -> list[Cursor]:
        """Cursors of the window at ``now``: the current frame and the frames ``offsets`` ahead.

        Once mode clamps at the end of the playlist (the last frame repeats,
        as in training); loop mode and later playlist entries continue into
        the next pass, which is the true future of the stream.
        """
        pos = self.position(now)
        if self.state is not PlayState.PLAYING:
            # A held frame has no future: what the robot is asked to do is to stay.
            return [self.locate(pos)] * len(offsets)
        return [self.locate(pos + int(o)) for o in offsets]

    def stream_index(self, now: float) -> int:
        """Monotonic frame counter of the published stream since the first start."""
        if self._t_first is None:
            return 0
        self._last_index = max(
            self._last_index, int(math.floor((now - self._t_first) * self.fps + 0.5))
        )
        return self._last_index

    def clip_time(self, now: float) -> tuple[Cursor, float]:
        """Current cursor and its time into its clip (s)."""
        c = self.locate(self.position(now))
        return c, c.frame / self.fps

    # ------------------------------------------------------------ control
    def start(self, now: float) -> bool:
        """Start (or resume). Returns True when this begins a fresh run that must be aligned."""
        if self.state is PlayState.PLAYING:
            return False
        fresh = self.state in (PlayState.WAITING, PlayState.FINISHED)
        if self.state is PlayState.FINISHED:
            self._anchor_pos = (
                0  # play again from the top (a seek made before start picks the frame)
            )
        if self._t_first is None:
            self._t_first = now
        self._anchor_t = now
        self.state = PlayState.PLAYING
        return fresh

    def pause(self, now: float) -> None:
        if self.state is PlayState.PLAYING:
            self._anchor_pos = self.position(now)
            self._anchor_t = now
            if self.state is PlayState.PLAYING:
                self.state = PlayState.PAUSED

    def seek(self, now: float, t: float) -> float:
        """Jump to ``t`` seconds into the current clip (clamped); returns the time applied."""
        pos = self.position(now)
        c = self.locate(pos)
        n = self.lengths[c.clip]
        frame = int(min(max(round(t * self.fps), 0), n - 1))
        self._anchor_pos = pos - c.frame + frame
        self._anchor_t = now
        if self.state is PlayState.FINISHED:
            self.state = PlayState.PAUSED
        return frame / self.fps

    def rebase(self, now: float) -> None:
        """The clock jumped backwards (simulation reset): continue from where we were."""
        self._anchor_pos = self._last_pos
        self._anchor_t = now
        if self._t_first is not None:
            self._t_first = now - (self._last_index + 1) / self.fps


class AlignedTimeline:
    """A :class:`Playback` plus the planar alignment of every pass.

    ``roots[i]`` = (pos (T_i, 3), quat (T_i, 4 wxyz)) of clip ``i`` of the
    playlist, in its recorded world frame. ``forward_axis`` says which body
    axis is "forward" for heading (x for the G1 pelvis, z for SMPL-X).
    """

    def __init__(
        self,
        roots: Sequence[tuple[np.ndarray, np.ndarray]],
        loop: bool,
        forward_axis: np.ndarray = G1_FORWARD,
        fps: float = windows.STREAM_FPS,
    ) -> None:
        self.roots = [(np.asarray(p, float), np.asarray(q, float)) for p, q in roots]
        # the dataset's estimate (m3imic_core.velocities), so a played clip carries training's numbers
        self.twists = [root_twist(p, q, fps) for p, q in self.roots]
        self.forward_axis = np.asarray(forward_axis, float)
        self.playback = Playback([p.shape[0] for p, _ in self.roots], loop=loop, fps=fps)
        self._align: dict[int, PlanarAlignment] = {}
        self._first_pass = 0

    def start(self, now: float, robot: RobotPose | None) -> bool:
        """Start or resume; a fresh run aligns its current frame to ``robot`` (None: as recorded)."""
        fresh = self.playback.start(now)
        if fresh:
            c = self.playback.locate(self.playback.position(now))
            pos, quat = self.roots[c.clip]
            if robot is None:
                a = IDENTITY
            else:
                a = align_pose(pos[c.frame], quat[c.frame], robot.yaw, robot.xy, self.forward_axis)
            self._align = {c.pass_index: a}
            self._first_pass = c.pass_index
        return fresh

    def alignment(self, pass_index: int) -> PlanarAlignment:
        """Alignment of a pass; later passes chain from the previous pass's last frame."""
        if pass_index in self._align:
            return self._align[pass_index]
        if pass_index < self._first_pass:
            return self._align[self._first_pass]
        known = max(k for k in self._align if k < pass_index)
        n_clips = len(self.roots)
        a = self._align[known]
        for p in range(known + 1, pass_index + 1):
            prev_pos, prev_quat = self.roots[(p - 1) % n_clips]
            end_pos, end_quat = a.apply(prev_pos[-1], prev_quat[-1])
            pos, quat = self.roots[p % n_clips]
            a = align_pose(
                pos[0],
                quat[0],
                float(heading(end_quat, self.forward_axis)),
                end_pos[:2],
                self.forward_axis,
            )
            self._align[p] = a
        # forget passes far behind (a loop can run for hours)
        for k in [k for k in self._align if k < pass_index - 2 and k != self._first_pass]:
            del self._align[k]
        return a

    def root_pose(self, c: Cursor) -> tuple[np.ndarray, np.ndarray]:
        """Aligned root position (3,) and orientation (4 wxyz) at a cursor."""
        pos, quat = self.roots[c.clip]
        return self.alignment(c.pass_index).apply(pos[c.frame], quat[c.frame])

    def root_velocity(self, c: Cursor) -> tuple[np.ndarray, np.ndarray]:
        """Aligned world linear (3,) and angular (3,) root velocity at a cursor: the recorded ones
        turned by the pass's heading alignment (a translation changes no velocity)."""
        lin, ang = self.twists[c.clip]
        a = self.alignment(c.pass_index)
        return a.rotate_vectors(lin[c.frame]), a.rotate_vectors(ang[c.frame])
