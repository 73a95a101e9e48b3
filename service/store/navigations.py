"""Navigations, controller leases and live replicas in the store: what lets any replica answer
for any robot and another replica take a robot over when its controller dies.

* A **navigation** is one ``navigate`` request: robot, map, goal, the request itself (JSON, so a
  new owner rebuilds the same planner and controller options), state, reason, ``owner`` (the
  replica assigned to drive it), ``epoch`` (of the lease it was driven under), the latest
  status (JSON) and timestamps. A robot has at most one active navigation: a new one
  cancels the previous with reason ``REPLACED`` in the same transaction.
* A **lease** gives one replica the right to command one robot until ``expires_at``; taking an
  expired (or released) lease increments its ``epoch``, which every command carries, so a robot
  can drop the commands of a replica that lost it.
* A **replica** row is a heartbeat: live while ``expires_at`` is in the future.

Times are the database's clock [s since the Unix epoch], so replicas' clocks may differ.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from schemas.robot import NavState

from .migrations import Transaction

ACTIVE = (NavState.PLANNING, NavState.FOLLOWING, NavState.RECOVERING)
"""The navigation states a controller drives (the others are final)."""

_ACTIVE_SQL = f"({', '.join(repr(s.value) for s in ACTIVE)})"
_NAV_COLUMNS = ("id, robot_id, map_id, goal_x, goal_y, goal_yaw, request, state, reason, owner, "
                "epoch, status, created_at, updated_at")


@dataclass(frozen=True)
class NavigationRecord:
    """One navigation row; ``request`` and ``status`` are JSON texts (``NavigateRequest``,
    ``NavigationStatus``)."""

    id: str
    robot_id: str
    map_id: str
    goal_x: float
    goal_y: float
    goal_yaw: float | None
    request: str
    state: str
    reason: str | None = None
    owner: str | None = None
    epoch: int = 0
    status: str | None = None
    created_at: float = 0.0
    updated_at: float = 0.0

    @property
    def active(self) -> bool:
        return self.state in ACTIVE


@dataclass(frozen=True)
class Lease:
    robot_id: str
    owner: str
    epoch: int
    expires_at: float


class NavigationSql:
    """The navigation, lease and replica operations; mixed into the SQL stores, which provide
    ``_transaction()`` and ``_now`` (the SQL expression of the database's clock [s])."""

    _now: str

    def _transaction(self):  # provided by the store
        raise NotImplementedError

    # ------------------------------------------------------------------ navigations
    def add_navigation(self, nav: NavigationRecord) -> NavigationRecord:
        """Insert ``nav`` (its timestamps are set here), cancelling the robot's active one
        (reason ``REPLACED``); returns the stored row."""
        with self._transaction() as tx:
            tx.execute(f"UPDATE navigations SET state = 'cancelled', reason = 'REPLACED', "
                       f"updated_at = {self._now} WHERE robot_id = ? AND state IN {_ACTIVE_SQL}",
                       (nav.robot_id,))
            tx.execute(f"INSERT INTO navigations ({_NAV_COLUMNS}) VALUES "
                       f"(?,?,?,?,?,?,?,?,?,?,?,?,{self._now},{self._now})",
                       (nav.id, nav.robot_id, nav.map_id, nav.goal_x, nav.goal_y, nav.goal_yaw,
                        nav.request, nav.state, nav.reason, nav.owner, nav.epoch, nav.status))
            return _nav(tx, "WHERE id = ?", (nav.id,))[0]

    def navigation(self, nav_id: str) -> NavigationRecord | None:
        with self._transaction() as tx:
            found = _nav(tx, "WHERE id = ?", (nav_id,))
        return found[0] if found else None

    def latest_navigation(self, robot_id: str) -> NavigationRecord | None:
        """The robot's active navigation, else its newest one."""
        with self._transaction() as tx:
            found = _nav(tx, f"WHERE robot_id = ? ORDER BY state IN {_ACTIVE_SQL} DESC, "
                             f"created_at DESC, updated_at DESC LIMIT 1", (robot_id,))
        return found[0] if found else None

    def active_navigations(self) -> list[NavigationRecord]:
        with self._transaction() as tx:
            return _nav(tx, f"WHERE state IN {_ACTIVE_SQL} ORDER BY created_at, id")

    def update_navigation(self, nav_id: str, *, state: str | None = None,
                          reason: str | None = None, status: str | None = None,
                          owner: str | None = None, epoch: int | None = None,
                          fence: tuple[str, int] | None = None) -> bool:
        """Set the given fields of an *active* navigation; ``False`` when it is not active
        any more (cancelled or replaced meanwhile: the caller must stop driving it) or, with
        ``fence=(owner, epoch)``, when that owner no longer holds the robot's unexpired lease
        of that epoch (a replica that froze and woke up must not overwrite its successor)."""
        given = (("state", state), ("status", status), ("owner", owner), ("epoch", epoch))
        sets: list[tuple[str, object]] = [(name, value) for name, value in given
                if value is not None]
        if state is not None:
            sets.append(("reason", reason))
        assignments = "".join(f"{name} = ?, " for name, _ in sets)
        fenced = "" if fence is None else (
            f" AND EXISTS (SELECT 1 FROM leases l WHERE l.robot_id = navigations.robot_id AND "
            f"l.owner = ? AND l.epoch = ? AND l.expires_at > {self._now})")
        with self._transaction() as tx:
            cur = tx.execute(f"UPDATE navigations SET {assignments}updated_at = {self._now} "
                             f"WHERE id = ? AND state IN {_ACTIVE_SQL}{fenced}",
                             (*[value for _, value in sets], nav_id, *(fence or ())))
            return cur.rowcount == 1

    def cancel_navigation(self, robot_id: str) -> NavigationRecord | None:
        """End the robot's active navigation (``cancelled``, reason ``CANCELLED``); the
        cancelled row, ``None`` when none was active."""
        with self._transaction() as tx:
            found = _nav(tx, f"WHERE robot_id = ? AND state IN {_ACTIVE_SQL}", (robot_id,))
            tx.execute(f"UPDATE navigations SET state = 'cancelled', reason = 'CANCELLED', "
                       f"updated_at = {self._now} WHERE robot_id = ? AND state IN {_ACTIVE_SQL}",
                       (robot_id,))
        return found[0] if found else None

    # ------------------------------------------------------------------ leases
    def acquire_lease(self, robot_id: str, owner: str, ttl: float) -> int | None:
        """Take (or keep) the robot's lease for ``ttl`` [s]: the epoch to command under, or
        ``None`` while another owner holds it. Taking it from nobody or from an expired owner
        increments the epoch; renewing one's own keeps it."""
        with self._transaction() as tx:
            row = tx.execute(
                f"INSERT INTO leases (robot_id, owner, epoch, expires_at) "
                f"VALUES (?, ?, 1, {self._now} + ?) ON CONFLICT (robot_id) DO UPDATE SET "
                f"owner = excluded.owner, expires_at = excluded.expires_at, epoch = CASE WHEN "
                f"leases.owner = excluded.owner AND leases.expires_at > {self._now} "
                f"THEN leases.epoch ELSE leases.epoch + 1 END "
                f"WHERE leases.owner = excluded.owner OR leases.expires_at <= {self._now} "
                f"RETURNING epoch", (robot_id, owner, ttl)).fetchone()
        return None if row is None else int(row[0])

    def renew_leases(self, owner: str, robot_ids: Iterable[str], ttl: float) -> set[str]:
        """Extend ``owner``'s unexpired leases of ``robot_ids`` by ``ttl`` [s]; the robots
        whose lease it still held (the others were lost: expired, maybe taken)."""
        ids = sorted(set(robot_ids))
        if not ids:
            return set()
        marks = ",".join("?" * len(ids))
        with self._transaction() as tx:
            rows = tx.execute(f"UPDATE leases SET expires_at = {self._now} + ? WHERE owner = ? "
                              f"AND expires_at > {self._now} AND robot_id IN ({marks}) "
                              f"RETURNING robot_id", (ttl, owner, *ids)).fetchall()
        return {r[0] for r in rows}

    def release_lease(self, robot_id: str, owner: str) -> None:
        """Give the lease up now: it expires now (the next owner takes it at once, with the
        next epoch; ``expires_at`` keeps the time the robot was last driven)."""
        with self._transaction() as tx:
            tx.execute(f"UPDATE leases SET expires_at = {self._now} WHERE robot_id = ? AND "
                       f"owner = ? AND expires_at > {self._now}", (robot_id, owner))

    def lease(self, robot_id: str) -> Lease | None:
        with self._transaction() as tx:
            row = tx.execute("SELECT robot_id, owner, epoch, expires_at FROM leases "
                             "WHERE robot_id = ?", (robot_id,)).fetchone()
        return None if row is None else Lease(row[0], row[1], int(row[2]), row[3])

    def now(self) -> float:
        """The database's clock [s since the Unix epoch]."""
        with self._transaction() as tx:
            return float(tx.execute(f"SELECT {self._now}").fetchone()[0])

    # ------------------------------------------------------------------ replicas
    def heartbeat(self, replica_id: str, ttl: float) -> None:
        """``replica_id`` is live for ``ttl`` [s] more."""
        with self._transaction() as tx:
            tx.execute(f"INSERT INTO replicas (id, started_at, expires_at) VALUES "
                       f"(?, {self._now}, {self._now} + ?) ON CONFLICT (id) DO UPDATE SET "
                       f"expires_at = excluded.expires_at", (replica_id, ttl))

    def remove_replica(self, replica_id: str) -> None:
        with self._transaction() as tx:
            tx.execute("DELETE FROM replicas WHERE id = ?", (replica_id,))

    def replica_loads(self) -> dict[str, int]:
        """The live replicas and the active navigations assigned to each."""
        with self._transaction() as tx:
            rows = tx.execute(
                f"SELECT r.id, (SELECT count(*) FROM navigations n WHERE n.owner = r.id AND "
                f"n.state IN {_ACTIVE_SQL}) FROM replicas r WHERE r.expires_at > {self._now} "
                f"ORDER BY r.id").fetchall()
        return {r[0]: int(r[1]) for r in rows}


def _nav(tx: Transaction, where: str, params: tuple = ()) -> list[NavigationRecord]:
    rows = tx.execute(f"SELECT {_NAV_COLUMNS} FROM navigations {where}", params).fetchall()
    return [NavigationRecord(*row) for row in rows]
