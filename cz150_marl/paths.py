"""Reference paths (paper III-B) and the virtual vehicle on them.

A pattern (kappa, gamma) is the figure-eight

    S1 straight and level, length 2/|kappa|
    T1 turn (kappa, gamma) through 270 deg of heading
    S2 straight and level, length 2/|kappa|
    T2 turn (-kappa, -gamma) through 270 deg of heading

whose straight legs cross and whose second turn undoes the first one's height change. Each
segment's reference (x, y, z, psi) comes from integrating that segment's trim from the end of the
previous segment. The trim kinematics are p_dot = Rz(psi) w_c with a constant w_c = R_y(theta)
R_x(phi) v_trim and psi_dot constant, so the integration is done in closed form (exact). Every
other reference quantity (airspeed, attitude, rates, actuator states, delta_cmd_ref, f_b) is the
segment's trim value. Arc length s is measured along the 3D path; s = V_r t in still air.

:class:`ReferencePath` (numpy, float64) describes one pattern for users and tests;
:class:`PathBank` stacks several patterns into torch tensors for the batched lookup and the
virtual-vehicle projection used by the environments. The modelling choices are in
docs/modelling.md, "Trims and paths" and "Virtual vehicle and path error".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import state as S
from cz150_marl.trim import Trim, trim

__all__ = [
    "K_REF",
    "GAMMA_REF",
    "K_CON",
    "GAMMA_CON",
    "Segment",
    "ReferencePath",
    "reference_path",
    "default_patterns",
    "PathBank",
    "PathLookup",
]

K_REF = (-0.02, -0.012, 0.012, 0.02)
GAMMA_REF = (-0.21, -0.11, 0.0, 0.11, 0.21)
K_CON = (-0.02, -0.012, 0.0, 0.012, 0.02)
GAMMA_CON = (-0.21, -0.11, 0.0, 0.11, 0.21)

# Sample columns of the dense path table.
_X, _Y, _Z, _PSI, _CHI, _TX, _TY, _TZ = range(8)
_NCOL = 8


def default_patterns(
    kappas: Sequence[float] = K_REF, gammas: Sequence[float] = GAMMA_REF
) -> list[tuple[float, float]]:
    """The paper's 20 patterns K_ref x Gamma_ref, kappa-major order."""
    return [(float(k), float(g)) for k in kappas for g in gammas]


@dataclass(frozen=True)
class Segment:
    """One segment of a pattern.

    Attributes:
        name: "S1", "T1", "S2" or "T2".
        trim: the segment's trim.
        s_start, s_end: arc-length interval [m].
        p_start: (3,) NED position at the start [m]. psi_start: heading at the start [rad].
    """

    name: str
    trim: Trim
    s_start: float
    s_end: float
    p_start: np.ndarray
    psi_start: float

    @property
    def length(self) -> float:
        return self.s_end - self.s_start

    @property
    def kappa(self) -> float:
        return self.trim.kappa

    @property
    def gamma(self) -> float:
        return self.trim.gamma


def _segment_kinematics(seg: Segment, tau: np.ndarray) -> np.ndarray:
    """Closed-form trim kinematics: (len(tau), 8) samples at times tau [s] since segment start."""
    w = seg.trim.velocity_ned
    rate = seg.trim.psi_dot
    psi = seg.psi_start + rate * tau
    out = np.empty((tau.size, _NCOL))
    c0, s0 = math.cos(seg.psi_start), math.sin(seg.psi_start)
    if abs(rate) < 1e-12:
        ix = tau * c0
        iy = tau * s0
        m00, m01, m10, m11 = ix, -iy, iy, ix
    else:
        c1, s1 = np.cos(psi), np.sin(psi)
        m00 = (s1 - s0) / rate
        m01 = (c1 - c0) / rate
        m10 = (c0 - c1) / rate
        m11 = (s1 - s0) / rate
    out[:, _X] = seg.p_start[0] + m00 * w[0] + m01 * w[1]
    out[:, _Y] = seg.p_start[1] + m10 * w[0] + m11 * w[1]
    out[:, _Z] = seg.p_start[2] + tau * w[2]
    out[:, _PSI] = psi
    out[:, _CHI] = psi + math.atan2(w[1], w[0])
    speed = float(np.linalg.norm(w))
    cp, sp = np.cos(psi), np.sin(psi)
    out[:, _TX] = (cp * w[0] - sp * w[1]) / speed
    out[:, _TY] = (sp * w[0] + cp * w[1]) / speed
    out[:, _TZ] = w[2] / speed
    return out


class ReferencePath:
    """The reference path of one pattern (kappa, gamma), see the module docstring.

    Attributes:
        kappa, gamma: the pattern's turn trim.
        airspeed: V_r of all trims [m/s].
        segments: the four :class:`Segment` in flight order.
        length: total 3D arc length [m]. duration: nominal time length / V_r [s].
    """

    def __init__(
        self,
        kappa: float,
        gamma: float,
        airspeed: float = 21.0,
        params: AircraftParams | None = None,
        turn_angle: float = 1.5 * math.pi,
        straight_factor: float = 2.0,
    ) -> None:
        if not (math.isfinite(kappa) and math.isfinite(gamma)):
            raise ValueError(f"kappa and gamma must be finite, got ({kappa}, {gamma})")
        if kappa == 0.0:
            raise ValueError("a pattern needs a turn: kappa must be non-zero")
        self.kappa, self.gamma, self.airspeed = float(kappa), float(gamma), float(airspeed)
        level = trim(0.0, 0.0, airspeed, params)
        turns = (trim(kappa, gamma, airspeed, params), trim(-kappa, -gamma, airspeed, params))
        straight = straight_factor / abs(kappa)
        plan = [
            ("S1", level, straight),
            ("T1", turns[0], airspeed * turn_angle / abs(turns[0].psi_dot)),
            ("S2", level, straight),
            ("T2", turns[1], airspeed * turn_angle / abs(turns[1].psi_dot)),
        ]
        segments: list[Segment] = []
        s, p, psi = 0.0, np.zeros(3), 0.0
        for name, tr, length in plan:
            seg = Segment(name, tr, s, s + length, p.copy(), psi)
            end = _segment_kinematics(seg, np.array([length / airspeed]))[0]
            segments.append(seg)
            s, p, psi = s + length, end[_X:_Z + 1].copy(), float(end[_PSI])
        self.segments = tuple(segments)
        self.length = s
        self.duration = s / airspeed
        self._end = p

    def n_steps(self, dt: float = 0.04) -> int:
        """Episode length in steps: the nominal time to fly the pattern, rounded.

        See docs/modelling.md, "Trims and paths".
        """
        return int(round(self.duration / dt))

    def segment_index(self, s: np.ndarray | float) -> np.ndarray:
        """Index (0-3) of the segment containing arc length s (clamped to the path)."""
        starts = np.array([seg.s_start for seg in self.segments[1:]])
        return np.searchsorted(starts, np.asarray(s), side="right")

    def sample(self, s: np.ndarray | float) -> dict[str, np.ndarray]:
        """Reference quantities at arc lengths s [m] (clamped to [0, length]).

        Returns:
            dict of arrays with leading shape ``np.shape(s)``: ``position`` (..., 3) NED [m],
            ``psi`` heading [rad] (unwrapped), ``course`` horizontal course [rad], ``tangent``
            (..., 3) unit tangent in NED, ``segment`` index, ``state`` (..., 16) with the
            reference position and heading filled in, ``delta_cmd`` (..., 4), ``kappa``,
            ``gamma``.
        """
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        flat = s.reshape(-1)
        idx = self.segment_index(flat)
        rows = np.empty((flat.size, _NCOL))
        for i, seg in enumerate(self.segments):
            mask = idx == i
            if mask.any():
                rows[mask] = _segment_kinematics(seg, (flat[mask] - seg.s_start) / self.airspeed)
        states = np.stack([self.segments[i].trim.state for i in idx]).copy()
        states[:, S.POS] = rows[:, _X:_Z + 1]
        states[:, S.PSI] = rows[:, _PSI]
        shape = s.shape
        return {
            "position": rows[:, _X:_Z + 1].reshape(*shape, 3),
            "psi": rows[:, _PSI].reshape(shape),
            "course": rows[:, _CHI].reshape(shape),
            "tangent": rows[:, _TX:_TZ + 1].reshape(*shape, 3),
            "segment": idx.reshape(shape),
            "state": states.reshape(*shape, 16),
            "delta_cmd": np.stack([self.segments[i].trim.delta_cmd for i in idx]).reshape(
                *shape, 4
            ),
            "kappa": np.array([self.segments[i].kappa for i in idx]).reshape(shape),
            "gamma": np.array([self.segments[i].gamma for i in idx]).reshape(shape),
        }

    def closure_error(self) -> np.ndarray:
        """End position minus start position (3,) [m]."""
        return self._end.copy()

    def segment_table(self) -> list[dict[str, float | str]]:
        """One row per segment: name, kappa, gamma, s_start, s_end, length, duration, psi_dot."""
        return [
            {
                "name": seg.name,
                "kappa": seg.kappa,
                "gamma": seg.gamma,
                "s_start": seg.s_start,
                "s_end": seg.s_end,
                "length": seg.length,
                "duration": seg.length / self.airspeed,
                "psi_dot": seg.trim.psi_dot,
            }
            for seg in self.segments
        ]

    def dense(self, ds: float) -> np.ndarray:
        """(ceil(length / ds) + 1, 8) samples every ds metres: x y z psi course tx ty tz."""
        n = int(math.ceil(self.length / ds)) + 1
        s = np.minimum(np.arange(n) * ds, self.length)
        idx = self.segment_index(s)
        rows = np.empty((n, _NCOL))
        for i, seg in enumerate(self.segments):
            mask = idx == i
            rows[mask] = _segment_kinematics(seg, (s[mask] - seg.s_start) / self.airspeed)
        return rows


def reference_path(
    kappa: float, gamma: float, airspeed: float = 21.0, params: AircraftParams | None = None
) -> ReferencePath:
    """The reference path of pattern (kappa, gamma); see :class:`ReferencePath`."""
    return ReferencePath(kappa, gamma, airspeed, params)


@dataclass
class PathLookup:
    """Reference quantities of a batch at arc lengths s (all torch tensors, leading dim B).

    Attributes:
        position: (B, 3) NED [m]. psi: (B,) heading [rad]. course: (B,) [rad].
        tangent: (B, 3) unit tangent. segment: (B,) long. state: (B, 16) trim state of the
        segment (position and heading *not* filled in). delta_cmd: (B, 4). f_b: (B, 3)
        specific force at trim [m/s^2]. kappa, gamma: (B,) scheduling parameters.
    """

    position: torch.Tensor
    psi: torch.Tensor
    course: torch.Tensor
    tangent: torch.Tensor
    segment: torch.Tensor
    state: torch.Tensor
    delta_cmd: torch.Tensor
    f_b: torch.Tensor
    kappa: torch.Tensor
    gamma: torch.Tensor


class PathBank:
    """Several patterns as padded torch tensors, for batched lookup and projection.

    The projection is the virtual vehicle of docs/modelling.md, "Virtual vehicle and path error".

    Args:
        patterns: (kappa, gamma) pairs; pattern index i refers to ``patterns[i]``.
        airspeed: trim airspeed [m/s].
        params: aircraft parameters.
        ds: spacing of the dense path table [m].
        window_back, window_ahead: the virtual vehicle searches for the closest point in
            [s_prev - window_back, s_prev + window_ahead] [m]; it never jumps to the other leg
            at the figure-eight crossing and never moves back by more than ``window_back``.
        dtype, device: of the tensors.
    """

    def __init__(
        self,
        patterns: Sequence[tuple[float, float]] | None = None,
        airspeed: float = 21.0,
        params: AircraftParams | None = None,
        ds: float = 0.5,
        window_back: float = 3.0,
        window_ahead: float = 15.0,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
    ) -> None:
        if ds <= 0 or window_back < 0 or window_ahead <= 0:
            raise ValueError("ds and window_ahead must be positive, window_back non-negative")
        if patterns is None:
            patterns = default_patterns()
        self.patterns = [tuple(map(float, p)) for p in patterns]
        if not self.patterns:
            raise ValueError("PathBank needs at least one pattern")
        self.paths = [ReferencePath(k, g, airspeed, params) for k, g in self.patterns]
        self.ds = float(ds)
        self.window_back, self.window_ahead = float(window_back), float(window_ahead)
        self.n_back = int(math.ceil(window_back / ds))
        self.window = self.n_back + int(math.ceil(window_ahead / ds)) + 1
        # Each pattern is a closed loop (T2 ends where S1 starts, heading included), so the
        # table holds two laps: lap 1 as sampled (rows every ds, the last at s = length) and
        # lap 2 its copy shifted by the closure, so a virtual vehicle that runs ahead of the
        # nominal schedule follows S1 again instead of the reference freezing at the end.
        dense = []
        for path in self.paths:
            lap = path.dense(ds)
            again = lap[1:].copy()
            again[:, _X:_Z + 1] += path.closure_error()
            again[:, _PSI] += float(lap[-1, _PSI] - lap[0, _PSI])
            dense.append(np.vstack([lap, again]))
        n_max = max(d.shape[0] for d in dense)
        table = np.stack([np.vstack([d, np.repeat(d[-1:], n_max - d.shape[0], 0)]) for d in dense])
        seg_starts = np.array([[s.s_start for s in p.segments] for p in self.paths])
        seg_state = np.array([[s.trim.state for s in p.segments] for p in self.paths])
        seg_cmd = np.array([[s.trim.delta_cmd for s in p.segments] for p in self.paths])
        seg_fb = np.array([[s.trim.specific_force for s in p.segments] for p in self.paths])
        seg_kg = np.array([[(s.kappa, s.gamma) for s in p.segments] for p in self.paths])

        def t(a: np.ndarray, dt: torch.dtype = dtype) -> torch.Tensor:
            return torch.as_tensor(a, dtype=dt, device=device)

        self.table = t(table)  # (P, n_max, 8): two laps per pattern
        self.n_samples = t(np.array([(d.shape[0] + 1) // 2 for d in dense]), torch.long)  # lap 1
        self.n_rows = 2 * self.n_samples - 1  # (P,) rows of both laps
        self.lengths = t(np.array([p.length for p in self.paths]))  # (P,)
        self.seg_starts = t(seg_starts)  # (P, 4)
        self.seg_state = t(seg_state)  # (P, 4, 16)
        self.seg_cmd = t(seg_cmd)  # (P, 4, 4)
        self.seg_fb = t(seg_fb)  # (P, 4, 3)
        self.seg_kg = t(seg_kg)  # (P, 4, 2)
        self.dtype, self.device = dtype, torch.device(device)

    def __len__(self) -> int:
        return len(self.patterns)

    def n_steps(self, dt: float = 0.04) -> torch.Tensor:
        """(P,) long: episode length of each pattern in steps."""
        return torch.tensor([p.n_steps(dt) for p in self.paths], device=self.device)

    def pattern_index(self, kappa: float, gamma: float) -> int:
        """Index of pattern (kappa, gamma); ValueError naming the known patterns if absent."""
        for i, (k, g) in enumerate(self.patterns):
            if abs(k - kappa) < 1e-12 and abs(g - gamma) < 1e-12:
                return i
        raise ValueError(f"unknown pattern ({kappa}, {gamma}); known: {self.patterns}")

    def lookup(self, pattern: torch.Tensor, s: torch.Tensor) -> PathLookup:
        """Reference quantities at arc length s (B,) of patterns ``pattern`` (B,) long.

        ``s`` beyond the pattern's length continues on a second lap (the loop is closed), up
        to twice the length.
        """
        length, n = self.lengths[pattern], self.n_samples[pattern]
        s = torch.minimum(torch.clamp(s, min=0.0), 2.0 * length)
        second, local = self._split_laps(s, length)
        i_local = torch.minimum((local / self.ds).floor().long(), n - 2).clamp(min=0)
        # Rows sit every ds except the last of a lap (at s = length): interpolate over the
        # true width.
        s0 = i_local.to(s.dtype) * self.ds
        width = torch.minimum(s0 + self.ds, length) - s0
        frac = ((local - s0) / width.clamp(min=1e-9)).clamp(0.0, 1.0).unsqueeze(-1)
        i0 = i_local + second.long() * (n - 1)
        r0 = self.table[pattern, i0]
        r1 = self.table[pattern, i0 + 1]
        row = r0 + frac * (r1 - r0)
        seg = (local.unsqueeze(-1) >= self.seg_starts[pattern, 1:]).sum(-1)
        tangent = row[:, _TX:_TZ + 1]
        return PathLookup(
            position=row[:, _X:_Z + 1],
            psi=row[:, _PSI],
            course=row[:, _CHI],
            tangent=tangent / tangent.norm(dim=-1, keepdim=True),
            segment=seg,
            state=self.seg_state[pattern, seg],
            delta_cmd=self.seg_cmd[pattern, seg],
            f_b=self.seg_fb[pattern, seg],
            kappa=self.seg_kg[pattern, seg, 0],
            gamma=self.seg_kg[pattern, seg, 1],
        )

    def preview(self, pattern: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """The next segment seen from arc length s (B,) of patterns ``pattern`` (B,) long:
        (B, 3) its kappa [1/m], its gamma [rad] and the arc length left to its start [m].

        After T2 the next segment is the next lap's S1 (the loop is closed), so the preview
        never runs out, on the second lap included.
        """
        _, seg, _, until = self._segment_at(pattern, s)
        nxt = (seg + 1) % self.seg_starts.shape[1]
        to_next = until.clamp(min=0.0)
        kg = self.seg_kg[pattern, nxt]
        return torch.stack((kg[:, 0], kg[:, 1], to_next), dim=-1)

    def blended_state(self, pattern: torch.Tensor, s: torch.Tensor, blend: float
                      ) -> torch.Tensor:
        """The segments' trim states (B, 16) blended across each segment boundary.

        Within ``blend / 2`` metres of a boundary the state is the linear blend of the two
        adjacent segments' trims, half of each at the boundary itself; elsewhere it is
        :meth:`lookup`'s ``state``. The closed loop's boundary T2 -> S1 (s = length) is
        blended like the others; s = 0 is not (there is no segment before the first lap's
        S1). ``blend`` must be positive and at most the shortest segment's length.
        """
        seg, w_prev, w_next = self._blend_weights(pattern, s, blend)
        return self._mix(self.seg_state, pattern, seg, w_prev, w_next)

    def blended_trims(self, pattern: torch.Tensor, s: torch.Tensor, blend: float
                      ) -> dict[str, torch.Tensor]:
        """Every per-segment trim quantity blended across the boundaries as
        :meth:`blended_state` blends the state: ``state`` (B, 16), ``delta_cmd`` (B, 4),
        ``f_b`` (B, 3), ``kappa`` and ``gamma`` (B,), with the ``segment`` (B,) long at s.
        """
        seg, w_prev, w_next = self._blend_weights(pattern, s, blend)
        kg = self._mix(self.seg_kg, pattern, seg, w_prev, w_next)
        return {"segment": seg,
                "state": self._mix(self.seg_state, pattern, seg, w_prev, w_next),
                "delta_cmd": self._mix(self.seg_cmd, pattern, seg, w_prev, w_next),
                "f_b": self._mix(self.seg_fb, pattern, seg, w_prev, w_next),
                "kappa": kg[:, 0], "gamma": kg[:, 1]}

    def blended_command(self, pattern: torch.Tensor, s: torch.Tensor, blend: float
                        ) -> torch.Tensor:
        """The segments' trim commands (B, 4) blended as :meth:`blended_trims` blends them."""
        seg, w_prev, w_next = self._blend_weights(pattern, s, blend)
        return self._mix(self.seg_cmd, pattern, seg, w_prev, w_next)

    def _blend_weights(self, pattern: torch.Tensor, s: torch.Tensor, blend: float
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(segment (B,) long, weight of the previous and of the next segment (B, 1)) at arc
        lengths s: 1/2 at a boundary, 0 from ``blend / 2`` away (:meth:`blended_state`).
        """
        second, seg, since, until = self._segment_at(pattern, s)
        w_prev = (0.5 - since / blend).clamp(min=0.0)
        w_prev = torch.where((seg == 0) & ~second, torch.zeros_like(w_prev), w_prev)
        w_next = (0.5 - until / blend).clamp(min=0.0)
        return seg, w_prev.unsqueeze(-1), w_next.unsqueeze(-1)

    def _mix(self, table: torch.Tensor, pattern: torch.Tensor, seg: torch.Tensor,
             w_prev: torch.Tensor, w_next: torch.Tensor) -> torch.Tensor:
        """Rows of a per-segment ``table`` (P, n_seg, D) mixed with the neighbours' rows."""
        n_seg = self.seg_starts.shape[1]
        prev = table[pattern, (seg - 1) % n_seg]
        nxt = table[pattern, (seg + 1) % n_seg]
        return (1.0 - w_prev - w_next) * table[pattern, seg] + w_prev * prev + w_next * nxt

    @property
    def shortest_segment(self) -> float:
        """The length of the shortest segment of any pattern [m]."""
        ends = torch.cat((self.seg_starts[:, 1:], self.lengths.unsqueeze(-1)), dim=-1)
        return float((ends - self.seg_starts).min())

    def _segment_at(self, pattern: torch.Tensor, s: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Where arc length s (B,) falls in its lap: (on the second lap (B,) bool, the segment
        index (B,) long, the arc length since the segment's start and until its end (B,) [m]).
        """
        length = self.lengths[pattern]
        s = torch.minimum(torch.clamp(s, min=0.0), 2.0 * length)
        second, local = self._split_laps(s, length)
        starts = self.seg_starts[pattern]
        seg = (local.unsqueeze(-1) >= starts[:, 1:]).sum(-1)
        ends = torch.cat((starts[:, 1:], length.unsqueeze(-1)), dim=-1)
        since = local - starts.gather(1, seg.unsqueeze(-1)).squeeze(-1)
        until = ends.gather(1, seg.unsqueeze(-1)).squeeze(-1) - local
        return second, seg, since, until

    @staticmethod
    def _split_laps(s: torch.Tensor, length: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(on the second lap (B,) bool, arc length within the lap (B,) in [0, length])."""
        second = s > length
        return second, torch.where(second, s - length, s)

    def project(self, pattern: torch.Tensor, s_prev: torch.Tensor, position: torch.Tensor
                ) -> torch.Tensor:
        """Virtual vehicle: arc length (B,) of the closest path point near s_prev.

        As in docs/modelling.md, "Virtual vehicle and path error", the closest dense sample in
        the search window is refined by projecting onto the local tangent, and the result is
        limited to [s_prev - window_back, 2 length] (the second lap of the closed loop, see
        :meth:`lookup`).

        Args:
            pattern: (B,) long pattern indices.
            s_prev: (B,) previous arc length [m].
            position: (B, 3) aircraft NED position [m].
        """
        length, n = self.lengths[pattern], self.n_samples[pattern]
        second, local = self._split_laps(s_prev, length)
        row = torch.minimum((local / self.ds).floor().long(), n - 1) + second.long() * (n - 1)
        base = row - self.n_back
        offs = torch.arange(self.window, device=position.device)
        idx = torch.minimum((base.unsqueeze(-1) + offs).clamp(min=0),
                            (self.n_rows[pattern] - 1).unsqueeze(-1))
        rows = self.table[pattern.unsqueeze(-1), idx]  # (B, W, 8)
        d2 = ((rows[..., _X:_Z + 1] - position.unsqueeze(1)) ** 2).sum(-1)
        j = d2.argmin(dim=-1, keepdim=True)
        best = rows.gather(1, j.unsqueeze(-1).expand(-1, -1, _NCOL)).squeeze(1)
        i_best = idx.gather(1, j).squeeze(1)
        # arc length of row i: min(i ds, L) on lap 1, L + min((i - (n - 1)) ds, L) on lap 2
        second = i_best > n - 1
        i_lap = torch.where(second, i_best - (n - 1), i_best).to(position.dtype)
        s_row = torch.minimum(i_lap * self.ds, length) + second.to(position.dtype) * length
        along = ((position - best[:, _X:_Z + 1]) * best[:, _TX:_TZ + 1]).sum(-1)
        s = s_row + along.clamp(-self.ds, self.ds)
        s = torch.maximum(s, s_prev - self.window_back)
        return torch.minimum(s.clamp(min=0.0), 2.0 * length)

    @staticmethod
    def path_frame_error(position: torch.Tensor, ref: PathLookup) -> torch.Tensor:
        """Position error p - p_ref in the path frame (B, 3): along-track, cross-track, down.

        Along-track is along the horizontal course, cross-track positive to the right of it,
        the third component is the NED down error z - z_ref.
        """
        e = position - ref.position
        c, s = torch.cos(ref.course), torch.sin(ref.course)
        return torch.stack(
            (c * e[:, 0] + s * e[:, 1], -s * e[:, 0] + c * e[:, 1], e[:, 2]), dim=-1
        )
