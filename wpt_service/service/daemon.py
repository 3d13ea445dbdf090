"""`wpt run`: fly a mission on a vehicle over MAVLink with the paper's controller.

Sequence: find the vehicle (HEARTBEAT), upload the mission (or download the vehicle's), learn
the local origin (GPS_GLOBAL_ORIGIN), arm, hand over to OFFBOARD, then control until the
mission ends: thrust zero, fins neutral, mode HOLD, disarmed.

Time follows the vehicle: the controller runs at control instants k*T of the vehicle's clock
(ODOMETRY time_usec), triggered by the telemetry sample that reaches each instant, with the
controller integrated over exactly T. So a vehicle running X times faster than real time, or
in lockstep, flies the same mission as in real time. Each setpoint carries the time_usec of
the sample it answers (lockstep simulators wait for it).

Observers: every 0.2 s of vehicle time DEBUG_VECT "WPT_LOS" (x = way-point index, y = distance
e in m, z = psi~ in rad), "WPT_WHATF" (w_hat forces, N), "WPT_WHATM" (w_hat moments, N m) and
"WPT_SPEED" (x = u_d, y = u, m/s);
a way-point switch sends MAV_CMD_DO_SET_MISSION_CURRENT so the vehicle's MISSION_CURRENT and
MISSION_ITEM_REACHED (and any ground station) follow the mission.

Failsafes: telemetry older than STALE_S (wall clock) or implausible (non-finite, or far beyond
what the vehicle can do) drives no control: a neutral setpoint is sent and a line logged (at
0.25 s, then each time the silence doubles); after 1 s the ODOMETRY stream is requested
again; a vehicle silent for `link_timeout` (default 10 s) ends the run ("lost the vehicle").
Samples implausible for over 1 s, or a controller whose output stops being finite, end it as
diverged. A vehicle that reboots (it comes back disarmed or without our mission) is set up
again.

Setup is patient: each step (upload, origin, stream rate, arm, OFFBOARD) is retried for up to
`setup_timeout` seconds (a vehicle may still be booting), with a progress line per failure;
a refusal that retrying cannot change (a mission the vehicle rejects) fails at once.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from wpt_service.analysis.recording import percentile, summarize
from wpt_service.core.autopilot import NEUTRAL, Saturation, StepResult, autopilot_step
from wpt_service.core.closed_loop import Series, SimResult, Trace
from wpt_service.core.estimator import estimate
from wpt_service.core.model import state_problem
from wpt_service.core.progress import ProgressWatch, progress_rule
from wpt_service.links.link import SPIN_S
from wpt_service.service.base import STATUS_SAMPLES, msg_stamp
from wpt_service.service.errors import (
    FlightEndedError,
    NoProgressError,
    SafetyBreachError,
    ServiceError,
)
from wpt_service.service.settings import (
    BLOCK_WAKE_S,
    DEBUG_PERIOD_S,
    DIVERGED_AFTER_S,
    ESTIMATE_GAP_S,
    INSTANT_TOLERANCE_S,
    MAX_TIME_JUMP_S,
    RATE_WINDOW_S,
    REREQUEST_AFTER_S,
    WAKE_AHEAD_S,
    Flight,
    Phase,
)
from wpt_service.service.setup import SetupPhase
from wpt_service.view.cycle import Cycle
from wpt_service.view.geometry import fence_zones
from wpt_service.wire.autopilots.profile import ACTUATORS, VELOCITY
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.contract import (
    InvalidSampleError,
    VehicleSample,
)

log = logging.getLogger("wpt")


class Service(SetupPhase):
    """One vehicle, one mission. `run()` blocks until the mission ends or `stop()` is called."""

    def _within_envelope(self, sample: VehicleSample) -> bool:
        """The sample inside the fence and above the maximum depth; if not, the flight is
        aborted (`_abort_for_safety`)."""
        if self.envelope is None:
            return True
        problem = self.envelope.breach(sample.eta[0], sample.eta[1], sample.eta[2])
        if problem is None:
            return True
        self._abort_for_safety(problem, sample)
        return False

    def _abort_for_safety(self, problem: str, sample: VehicleSample) -> None:
        """A breach: neutral setpoint now, a STATUSTEXT, and the flight ends (finish(): thrust
        zero, fins neutral, HOLD, disarmed)."""
        n, e, d = sample.eta[0:3]
        self.breach = problem
        self.ended = (
            f"safety: {problem} at t = {sample.t:.2f} s (north {n:.1f}, east {e:.1f}, "
            f"depth {d:.1f} m): flight aborted, thrust zero, HOLD"
        )
        self.send_setpoint(NEUTRAL, msg_stamp(sample.t))
        self.link.send(
            mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_CRITICAL, f"wpt: BREACH {problem}: abort"[:50].encode()
            )
        )

    def _watch_progress(self, sample: VehicleSample, res: StepResult, stamp: int) -> None:
        """The progress watch (core/progress.py) on this control cycle: a flight that goes
        nowhere ends with a neutral setpoint and a STATUSTEXT (finish(): HOLD, disarmed)."""
        if self.progress is None:
            rule = progress_rule(self.veh, self.waypoints, sample.eta, self.turn_radius_m)
            self.progress = ProgressWatch(rule)
        i = res.state.guidance.index
        e = math.dist(self.waypoints[i].position, sample.eta[0:3])
        one = np.array
        if self.progress.observe(one([sample.t]), one([i]), one([e]), one([sample.eta[2]])) is None:
            return
        verdict = self.progress.verdict
        assert verdict is not None
        self.watched = verdict
        self.ended = verdict.text(self.progress.rule)
        self.send_setpoint(NEUTRAL, stamp)
        self.link.send(
            mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_CRITICAL, verdict.statustext().encode()
            )
        )

    def _estimated(self, sample: VehicleSample) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(eta, nu) the controller flies on: the sample, or the estimator's state after it
        (settings.estimator; core/estimator.py)."""
        est = self.settings.estimator
        if est is None:
            return sample.eta, sample.nu
        if self._est_gains is None:
            self._est_gains = est.gains(self.period)
        a = self.ap
        w_hat = a.controller.w_hat  # the controller's own, as the offline loop's estimator
        c = a.command
        self._est = estimate(
            self.veh.p,
            est,
            self._est_gains,
            self._est,
            (*sample.eta, *sample.nu),
            sample.t,
            sample.t,  # the vehicle stamps what it sends: its age is not known here
            (c.rpm, c.rudder, c.dive),
            w_hat,
            ESTIMATE_GAP_S,
        )
        return self._est.eta, self._est.nu

    def control_cycle(self, sample: VehicleSample, received_wall: float) -> None:
        """One control instant: guidance + controller + allocation, setpoint out. The setpoint
        carries the vehicle's own stamp; everything else runs on the flight's clock (the
        vehicle's, run on through a reboot that sent it back: `_flight_offset`)."""
        stamp = msg_stamp(sample.t)
        if self._flight_offset:
            sample = replace(sample, t=sample.t + self._flight_offset)
        eta, nu = self._estimated(sample)
        res = autopilot_step(
            self.veh,
            self.cfg,
            self.ap,
            self.waypoints,
            eta,
            nu,
            sample.t,
            self.period,
        )
        c = res.command
        if not all(math.isfinite(x) for x in (c.rpm, c.rudder, c.dive)):
            self.ended = f"diverged at t = {sample.t:.2f} s: the controller's output is not finite"
            return
        self.ap = res.state
        self._last_eta = sample.eta
        self.send_setpoint(res.command, stamp, res)
        sent = self.clock.now()
        self.timing.latency.append(sent - received_wall)
        self.sent_wall.append((sample.t, sent))
        if self.settings.status_every > 0:
            self._status_latency.append(sent - received_wall)
            self._status(sample.t)
        self._record(sample, res)
        self.alive.beat(sent)  # the container's health: this loop cycles
        if self.view is not None and self.view.due(sample.t):
            self._show(sample, res)
        if res.event is not None:
            self._on_reached(res, sample)
        if res.complete:
            self.complete = True
            return
        self._watch_progress(sample, res, stamp)
        if sample.t >= self._next_debug and res.law is not None and res.los is not None:
            self._next_debug = sample.t + DEBUG_PERIOD_S
            self._debug(sample, res, stamp)

    def _show(self, sample: VehicleSample, res: StepResult) -> None:
        """The control cycle to the viewer (`view`): the mission first, at the first cycle."""
        view = self.view
        assert view is not None
        if not self._view_mission:
            self._view_mission = True
            fence = self.envelope.fence if self.envelope is not None else None
            view.mission(sample.eta, self.waypoints, fence_zones(fence), self.origin, sample.t)
        law, los, c = res.law, res.los, res.command
        sat = res.saturation if law is not None else Saturation()
        index = len(self.waypoints) if res.complete else res.state.guidance.index
        view.cycle(
            Cycle(
                t=sample.t,
                eta=sample.eta,
                waypoint=index,
                u=sample.nu[0],
                u_d=self.waypoints[min(index, len(self.waypoints) - 1)].speed,
                actuators=(c.rpm, c.rudder, c.dive),
                saturated=(sat.thrust, sat.rudder, sat.dive),
                w_hat=tuple(self.ap.controller.w_hat),
                e=None if los is None else los.e,
                theta_d=None if los is None else los.theta_d,
                psi_d=None if los is None else los.psi_d,
                z1=None if law is None else tuple(law.z1.tolist()),
                z2=None if law is None else tuple(law.z2.tolist()),
                v2=None if law is None else law.v2,
            )
        )

    def _status(self, t: float) -> None:
        """Every settings.status_every of vehicle time in flight, a line: the way-point, the
        cycles and overruns so far, and the state-to-setpoint p99 of the cycles since the
        last line (a long flight's health, read as it flies)."""
        n, tm = self.timing.latency.appended, self.timing
        if self._status_from is None:
            self._flight_start = t if self._flight_start is None else self._flight_start
            self._status_from = (t, n, tm.overruns, tm.stale_events)
            return
        t0, n0, overruns0, stale0 = self._status_from
        if t - t0 < self.settings.status_every:
            return
        lat = sorted(self._status_latency)
        flown = round(t - (self._flight_start or t0))
        h, rest = divmod(flown, 3600)
        index = min(self.ap.guidance.index, len(self.waypoints) - 1)
        self.out(
            f"status at t = {t:.1f} s ({h}:{rest // 60:02d}:{rest % 60:02d} in flight): "
            f"way-point {index + 1}/{len(self.waypoints)}; {n} cycles (+{n - n0}), "
            f"{tm.overruns} overruns (+{tm.overruns - overruns0}), {tm.stale_events} stale "
            f"(+{tm.stale_events - stale0}); state-to-setpoint p99 "
            f"{1e3 * percentile(lat, 99):.2f} ms over the last {t - t0:.0f} s"
        )
        self._status_from = (t, n, tm.overruns, tm.stale_events)
        self._status_latency = Series(STATUS_SAMPLES)

    @property
    def trace(self) -> Trace:
        """The flown samples so far (built from `rows`: not for every control cycle)."""
        return self.rows.trace()

    def _record(self, sample: VehicleSample, res: StepResult) -> None:
        c = res.command  # the service sees its commands, not the actuators
        self.rows.record(
            sample.t, sample.eta, sample.nu, res, (c.rpm, c.rudder, c.dive), self.waypoints
        )

    def _on_reached(self, res: StepResult, sample: VehicleSample) -> None:
        ev = res.event
        assert ev is not None
        self.events.append(ev)
        w = self.ap.controller.w_hat
        self.out(
            f"way-point {ev.reached + 1}/{len(self.waypoints)} reached at t = {ev.t:.1f} s, "
            f"{ev.distance:.2f} m; w_hat = ({w[0]:.0f}, {w[1]:.0f}, {w[2]:.0f}) N"
        )
        nxt = ev.reached + 1
        offset = self.profile.seq_offset
        if nxt < len(self.waypoints):
            self._set_mission_current(self.waypoints[nxt].seq + offset)
        else:  # the last way-point: the mission is complete
            self._set_mission_current(len(self.items or ()) + offset)

    def _debug(self, sample: VehicleSample, res: StepResult, t_us: int) -> None:
        law, los = res.law, res.los
        assert law is not None and los is not None
        w = self.ap.controller.w_hat
        index = self.ap.guidance.index
        u_d = self.waypoints[min(index, len(self.waypoints) - 1)].speed
        for name, v in (
            (b"WPT_LOS", (float(index), float(los.e), float(law.z1[2]))),
            (b"WPT_WHATF", w[0:3]),
            (b"WPT_WHATM", w[3:6]),
            (b"WPT_SPEED", (u_d, sample.nu[0], 0.0)),
        ):
            self.link.send(mavlink.MAVLink_debug_vect_message(name, t_us, *map(float, v)))

    def handle_odometry(self, msg: Message, received_wall: float) -> None:
        """A state message (ODOMETRY, or ArduPilot's pair): a control cycle at each instant."""
        try:
            sample = self._sample_of(msg)
            if sample is None:
                return
            problem = state_problem(sample.eta, sample.nu, self.top_speed)
            if problem is not None:
                raise InvalidSampleError(f"implausible {msg.get_type()}: {problem}")
            last = self._last_good_t
            flowing = received_wall - self._last_sample_wall < 1.0  # not after a silence
            if last is not None and flowing and sample.t > last + MAX_TIME_JUMP_S:
                raise InvalidSampleError(
                    f"{msg.get_type()} time jumps {sample.t - last:.3g} s ahead"
                )
        except InvalidSampleError as exc:
            self.timing.invalid_samples += 1
            self._reject(str(exc).split(":")[0], f"{exc}; neutral setpoint")
            if self._invalid_since is None:
                self._invalid_since = received_wall
            elif received_wall - self._invalid_since > DIVERGED_AFTER_S and self.ended is None:
                last = self.rows.last_t
                t = last if last is not None else self.vehicle_s(msg)
                self.ended = (
                    f"diverged at t = {t:.2f} s: {exc} for "
                    f"{received_wall - self._invalid_since:.1f} s"
                )
            self.send_setpoint(NEUTRAL, msg_stamp(self.vehicle_s(msg)))
            return
        self._invalid_since = None
        self._last_good_t = sample.t
        self._psi = sample.eta[5]
        self._sample_gap = received_wall - self._last_sample_wall
        self._last_sample_wall = received_wall
        if self._within_envelope(sample):
            self._at_instant(sample, received_wall)

    def _at_instant(self, sample: VehicleSample, received_wall: float) -> None:
        """A control cycle if `sample` falls on a control instant of the vehicle's clock (the
        instants it skipped counted as overruns)."""
        if self._next_t is None or sample.t < self._next_t - 10 * self.period:
            self._anchor(sample.t)
        assert self._next_t is not None
        if sample.t + INSTANT_TOLERANCE_S < self._next_t:
            return  # between control instants
        skipped = int((sample.t - self._next_t) / self.period + 1e-6)
        self.timing.overruns += skipped
        # the instants counted from their anchor, not summed: a sum drifts by ulps each
        # period, past INSTANT_TOLERANCE_S within minutes on a vehicle up for weeks
        anchor, k = self._instants
        self._instants = (anchor, k + skipped + 1)
        self._next_t = anchor + (k + skipped + 1) * self.period
        self._watch_rate(sample.t)
        self.control_cycle(sample, received_wall)

    def _anchor(self, t: float) -> None:
        """The first sample, or the vehicle's clock went back (it restarted): the control
        instants anchor at its time `t`, and the flight's clock runs on from its last cycle."""
        last = self.rows.last_t
        if last is not None and t + self._flight_offset < last:  # after a setup again too
            self._flight_offset = last + self.period - t
        self._continuous = self._continuous and self._next_t is None
        self._next_t = t
        self._instants = (t, 0)
        self._rate_window = (t, self.timing.overruns)

    def _watch_rate(self, t: float) -> None:
        """Every RATE_WINDOW_S of vehicle time: if more than a tenth of the control instants
        had no sample (the stream slowed: another client may have changed its rate), ask for
        the rate again and say so."""
        t0, overruns0 = self._rate_window
        if t - t0 < RATE_WINDOW_S:
            return
        missed = self.timing.overruns - overruns0
        if missed > 0.1 * (t - t0) / self.period:
            self._reject(
                "slow ODOMETRY",
                f"{missed} of {round((t - t0) / self.period)} "
                f"control instants had no sample; asking for {1 / self.period:g} Hz "
                "again",
            )
            self._ask_for_odometry()
        self._rate_window = (t, self.timing.overruns)

    def _vehicle_lost_control(self) -> bool:
        """Disarmed (it rebooted) or out of OFFBOARD (it failed safe) since our hand-over."""
        hb = self._heartbeat
        if hb is None:
            return False
        return (
            not (hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            or hb.custom_mode != self.profile.control
        )

    def run(self, fly: Callable[[Service], None] | None = None) -> bool:
        """Setup -> Flying (<-> Recovering) -> Finishing -> Done; True when the mission
        completed. Raises FlightEndedError when the flight ended early (lost, diverged).
        `fly` flies the vehicle once it is handed over: by default `Service.fly`, this
        thread's own loop; a fleet passes its shared loop's (service.fleet.FlightLoop)."""
        self._enter(Phase.SETUP)
        self.setup()
        self._enter(Phase.FLYING)
        self._cpu0 = time.process_time()  # a measurement, not a clock the loop waits on
        self._next_gcs_hb = self.clock.now()
        try:
            (fly or Service.fly)(self)
        finally:
            self.timing.cpu_s = time.process_time() - self._cpu0
            self._enter(Phase.FINISHING)
            self.finish()
            self._enter(Phase.DONE)
            self._note_end()
        if self.ended is not None and not self.complete:
            error = (
                SafetyBreachError
                if self.breach
                else NoProgressError
                if self.watched
                else FlightEndedError
            )
            raise error(self.ended)
        return self.complete

    def _note_end(self) -> None:
        """The flight's end in the viewer's log."""
        if self.view is None:
            return
        if self.complete:
            self.view.note(f"mission complete: {len(self.events)}/{len(self.waypoints)} way-points")
        else:
            why = self.ended or "stopped before the mission completed"
            self.view.note(f"flight ended: {why}", mavlink.MAV_SEVERITY_ERROR)

    def fly(self) -> None:
        """Control instants until the mission completes, the flight ends or stop() is called;
        a vehicle that leaves our control is set up again (Recovering)."""
        while True:
            flight = self.fly_once(self._receive_timeout(self.clock.now()))
            if flight is Flight.OVER:
                return
            if flight is Flight.LOST_CONTROL:
                self.recover()

    def fly_once(self, timeout: float, woke: float | None = None) -> Flight:
        """One pass of the flight loop: the ground station's HEARTBEAT when due, what the
        link holds (waiting up to `timeout`), a control cycle for each ODOMETRY at a control
        instant (the newest alone with `newest_state_only`), then the link watch. `woke`:
        when the caller woke for this input (a loop serving many vehicles), the latency's
        start; by default when the input is read."""
        if self._stop or self.complete:
            return Flight.OVER
        now = self.clock.now()
        if now >= self._next_gcs_hb:
            self._send_gcs_heartbeat()
            self._next_gcs_hb = now + 1.0
        batch = self.link.receive(timeout)
        received = self.clock.now() if woke is None else woke
        if batch:
            self._last_rx = now
        # the states to fly on: every one from the vehicle; in a fleet's loop the newest of
        # each kind alone, since an older one a loop that fell behind finds overtaken is not
        # worth answering (its instant is an overrun, which the loop reports). Alone, every
        # state is answered: a vehicle faster than real time sends several between two
        # passes, each a control instant.
        states = [
            k
            for k, (msg, _) in enumerate(batch)
            if msg.get_type() in self._state_messages and self._from_vehicle(msg)
        ]
        if self.newest_state_only:  # the last index of each kind
            states = list({batch[k][0].get_type(): k for k in states}.values())
        fly_on = set(states)
        for k, (msg, _) in enumerate(batch):
            self._observe(msg)
            if k in fly_on and not self.breach:
                self.handle_odometry(msg, received)
            if self.complete:
                return Flight.OVER
        self._watch_link(self.clock.now())
        if self.ended is not None:
            return Flight.OVER
        if self._vehicle_lost_control():
            return Flight.LOST_CONTROL
        return Flight.ON

    def recover(self) -> None:
        """The vehicle left our control: set it up again, then fly on."""
        self._enter(Phase.RECOVERING)
        self._recover()
        self._enter(Phase.FLYING)

    def _receive_timeout(self, now: float) -> float:
        """Wait "spin": poll without sleeping just before the next state is due, and while
        states come faster than the period (lockstep: waking from select costs ~0.1 ms, most
        of a cycle); sleep otherwise (the setpoint sent, the next state 20 ms away).
        Wait "block": sleep until a datagram arrives, waking at
        least every BLOCK_WAKE_S to watch the link."""
        if not self.link.spin:
            return max(0.0, min(BLOCK_WAKE_S, self._next_gcs_hb - now))
        wake = self._last_sample_wall + self.period - WAKE_AHEAD_S  # the next state, early
        expecting = wake <= now <= wake + WAKE_AHEAD_S + SPIN_S  # not when it is overdue
        # states faster than the period (a lockstep vehicle): the next follows our setpoint
        paced = self._sample_gap < 0.5 * self.period and now - self._last_rx < SPIN_S
        quiet = not (expecting or paced)
        timeout = min(0.005, wake - now) if now < wake else 0.005
        return self.link.poll_timeout(quiet, timeout)

    def _watch_link(self, now: float) -> None:
        """Stale telemetry: neutral setpoints, a line at 0.25 s and at each doubling of the
        silence, the stream re-requested after 1 s; a silent vehicle ends the run."""
        silent = now - self._last_frame_wall
        if silent > self.settings.link_timeout:
            t = self.rows.last_t or 0.0
            self.ended = f"lost the vehicle at t = {t:.2f} s (silent for {silent:.1f} s)"
            return
        stale = now - self._last_sample_wall
        if stale <= self.settings.stale_after:
            self._stale_logged = 0.0
            return
        if self._stale_logged == 0.0:
            self.timing.stale_events += 1
            self._continuous = False
        if stale >= max(self.settings.stale_after, 2 * self._stale_logged):
            log.warning("telemetry stale for %.2f s: neutral setpoints", stale)
            if self.view is not None:
                self.view.note(
                    f"failsafe: telemetry stale for {stale:.2f} s: neutral setpoints",
                    mavlink.MAV_SEVERITY_WARNING,
                )
            self._stale_logged = stale
            self.send_setpoint(NEUTRAL, 0)
            if stale >= REREQUEST_AFTER_S:  # the stream may have been stopped: ask again
                self._ask_for_odometry()

    def finish(self) -> None:
        """End of mission or shutdown: thrust zero, fins neutral, HOLD, disarm (best effort)."""
        if not self.handed_over:
            return  # never armed by us: leave the vehicle as we found it
        self.handed_over = False
        for _ in range(3):
            self.send_setpoint(NEUTRAL, 0)
        for cmd, params in (
            (mavlink.MAV_CMD_DO_SET_MODE, self.profile.set_mode_params(self.profile.hold_mode)),
            (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,)),
        ):
            try:
                self.command(cmd, *params, timeout=0.5, retries=2)
            except ServiceError as exc:
                log.warning("%s", exc)

    def summary(self) -> dict:
        """wpt simulate's summary of the flown samples, plus the loop's timing."""
        lat = sorted(self.timing.latency)
        out: dict = {"reached": len(self.events), "total": len(self.waypoints)}
        trace = self.trace
        if trace.t:
            res = SimResult(
                vehicle=self.veh.name,
                waypoints=self.waypoints,
                start=trace.eta[0],
                trace=trace,
                events=self.events,
                complete=self.complete,
                sim_time_s=trace.t[-1] - trace.t[0],
                # the same span in wall time: first to last control cycle (not setup, not end)
                wall_time_s=self.sent_wall[-1][1] - self.sent_wall[0][1],
                final_w_hat=self.ap.controller.w_hat,
                watched=self.watched,
                watched_because=(self.ended or "") if self.watched else "",
            )
            out = summarize(res)
            if self.profile.setpoint != ACTUATORS:
                # at the guidance level the fins are the autopilot's, not the controller's
                # (and on ArduSub the propeller too): their saturation here means nothing
                out["saturation_fraction"] = None
                if self.profile.setpoint == VELOCITY:
                    out["thrust_saturation_fraction"] = None
        out["profile"] = self.profile.name
        out["estimator"] = "off" if self.settings.estimator is None else "on"
        cycles = self.timing.latency.appended  # `lat` is a bounded sample of them
        out.update(
            cycles=cycles,
            latency_median_ms=None if not lat else 1e3 * lat[len(lat) // 2],
            latency_p99_ms=None if not lat else 1e3 * percentile(lat, 99),
            overruns=self.timing.overruns,
            # the process's CPU per control cycle while flying, ms (one vehicle per process)
            cpu_per_cycle_ms=1e3 * self.timing.cpu_s / cycles if cycles else None,
            stale_events=self.timing.stale_events,
            invalid_samples=self.timing.invalid_samples,
            foreign_frames=self.timing.foreign_frames,
        )
        st = self.link.codec.stats
        out["link"] = {
            "received": st.received,
            "undecoded": st.undecoded,  # telemetry the loop never reads (leave_undecoded)
            "lost": st.lost if st.counts_loss else None,  # None: not counted (Link.skip)
            "bad_frames": st.bad_frames,
            "bad_signatures": st.bad_signature,
            "foreign_datagrams": getattr(self.link.transport, "foreign", 0),
            "oversized_samples": getattr(self.link.transport, "oversized", 0),
            "bad_encoding_samples": getattr(self.link.transport, "bad_encoding", 0),
            "skipped_samples": getattr(self.link.transport, "skipped", 0),  # UNREAD_TELEMETRY
        }
        return out
