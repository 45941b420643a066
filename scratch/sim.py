"""In-memory replay of a Carmen log through the daemon's logic (baseline or tracking)."""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from roomrec_core import RoomModel, decide
from roomrec_core import model as core_model
from roomrec_core import tracking as tr
from roomrec_core.datasets.carmen import load_station_views
from roomrec_core.duplicates import find_duplicates, merge_duplicate
from roomrec_core.geometry import Pose2
from roomrec_core.world import rooms_to_search

MAX_M, MAX_RAD = 0.5, math.radians(5)
import os
DEBUG = {int(x) for x in os.environ.get("DEBUG_VIEWS", "").split(",") if x}
CFG = core_model.MaintenanceConfig()


@dataclass
class World:
    models: dict[int, RoomModel] = field(default_factory=dict)
    truth: dict[int, Pose2] = field(default_factory=dict)  # world_from_room
    views: dict[int, list[int]] = field(default_factory=dict)  # views merged into the room
    edges: list[tr.EdgeTransform] = field(default_factory=list)
    next_id: int = 1
    kd: dict[int, cKDTree] = field(default_factory=dict)

    def found(self, view, pts) -> int:
        rid = self.next_id
        self.next_id += 1
        self.models[rid] = RoomModel.from_points(pts, seen_at_s=view.t_s)
        self.truth[rid] = view.world_from_scan
        self.views[rid] = [view.index]
        self.kd.pop(rid, None)
        return rid

    def add_edge(self, e: tr.EdgeTransform) -> None:
        if e.a == e.b:
            return
        for k, old in enumerate(self.edges):
            if {old.a, old.b} == {e.a, e.b}:
                return  # keep the first (refinement later)
        self.edges.append(e)


def covered(world: World, allviews, view, radius=0.3) -> bool:
    pts_w = view.world_from_scan.apply(view.points_xy)
    for rid, vs in world.views.items():
        if rid not in world.models:
            continue
        if rid not in world.kd:
            world.kd[rid] = cKDTree(np.concatenate(
                [allviews[i].world_from_scan.apply(allviews[i].points_xy) for i in vs]))
        d, _ = world.kd[rid].query(pts_w, distance_upper_bound=radius)
        if np.mean(np.isfinite(d)) >= 0.7:
            return True
    return False


def err(world, rid, pose, view):
    truth = world.truth[rid].inverse() @ view.world_from_scan
    return pose.distance_to(truth)


def merge_job(world: World, robot: dict, stats: Counter, allviews) -> None:
    pairs = find_duplicates(world.models, threshold=0.7)
    gone = set()
    for pair in pairs:
        s, a = pair.survivor_id, pair.absorbed_id
        if s in gone or a in gone or s not in world.models or a not in world.models:
            continue
        T = pair.survivor_from_absorbed
        if robot.get("check_map"):
            found = tr.path_transform(world.edges, a, s)
            if found is not None:
                s_from_a, length = found
                dt, dr = T.distance_to(s_from_a)
                if dt > 1.0 + 0.05 * length or dr > math.radians(5) + math.radians(0.5) * length:
                    stats["merge_refused_by_map"] += 1
                    continue
        truth = world.truth[s].inverse() @ world.truth[a]
        e_m, e_r = T.distance_to(truth)
        stats["merges"] += 1
        if e_m > MAX_M or e_r > MAX_RAD:
            stats["false_merges"] += 1
        world.models[s] = core_model.merge_models(world.models[s], world.models[a], T, config=CFG)
        del world.models[a]
        world.views[s] += world.views.pop(a)
        world.kd.pop(s, None)
        world.kd.pop(a, None)
        gone.add(a)
        new_edges = []
        for e in world.edges:
            ea, eb, tf = e.a, e.b, e.a_from_b
            if ea == a:
                ea, tf = s, T @ tf
            if eb == a:
                eb, tf = s, tf @ T.inverse()
            if ea != eb:
                new_edges.append(replace(e, a=ea, b=eb, a_from_b=tf))
        world.edges = []
        for e in new_edges:
            world.add_edge(e)
        robot["hyps"] = [
            replace(h, room_id=s, pose=T @ h.pose) if h.room_id == a else h for h in robot["hyps"]
        ]
        if robot.get("room") == a:
            robot["room"] = s
        robot["pending"] = [(k, lin, s if r == a else r, T @ p if r == a else p, pts)
                            for k, lin, r, p, pts in robot["pending"]]


def run(log, mode="track", odometry=False, kidnap_every=0, merge_every=20, seed=0, verbose=False):
    views = load_station_views(log)
    rng = np.random.default_rng(seed)
    world = World()
    stats: Counter = Counter()
    robot = {"hyps": [], "prev": None, "room": None, "pending": [], "check_map": mode == "track",
             "prev_t": None}
    k = 0
    sent = 0
    kidnaps = []  # (first scan number after kidnap, recovered within 5?)
    since_kidnap = None
    order = []
    i = 0
    while i < len(views):
        order.append(i)
        i += 1
    idx = 0
    t0 = time.perf_counter()
    prev_view = None
    while idx < len(views):
        view = views[idx]
        sent += 1
        kidnapped = False
        if kidnap_every and sent % kidnap_every == 0 and prev_view is not None:
            # carried 20 m or more along the log
            p0 = np.array([prev_view.world_from_scan.x, prev_view.world_from_scan.y])
            j = idx
            while j < len(views) and np.hypot(views[j].world_from_scan.x - p0[0],
                                              views[j].world_from_scan.y - p0[1]) < 20.0:
                j += 1
            if j >= len(views):
                break
            idx = j
            view = views[idx]
            kidnapped = True
            kidnaps.append({"start": sent, "ok": None, "inmap": False})
        in_map = covered(world, views, view)
        pts = view.points_xy
        # motion
        motion = None
        odo_delta = None
        if odometry and prev_view is not None and not kidnapped:
            step = prev_view.world_from_scan.inverse() @ view.world_from_scan
            dist = math.hypot(step.x, step.y)
            dx, dy = rng.normal(0.0, 0.05 * dist, 2)
            dth = rng.normal(0.0, math.radians(1.0) * dist)
            odo_delta = Pose2(step.x + dx, step.y + dy, step.theta + dth)
        outcome, rid, pose = None, None, None
        res = None
        if mode == "baseline":
            hint = None if kidnapped else robot["room"]
            ids, searched = rooms_to_search(hint_room_id=hint, all_room_ids=list(world.models),
                                            edges=[(e.a, e.b) for e in world.edges])
            d = decide({r: world.models[r] for r in ids}, pts, 0.7) if ids else None
            if (d is None or d.outcome == "unrecognized") and searched == "hint":
                d = decide(world.models, pts, 0.7)
            if d is not None and d.outcome == "recognized":
                outcome, rid, pose = "recognized", d.room_id, d.match.pose
                world.models[rid] = core_model.merge_scan(world.models[rid], pts, pose,
                                                          now_s=view.t_s, config=CFG)
                world.views[rid].append(view.index)
                world.kd.pop(rid, None)
                if robot["room"] is not None and robot["room"] != rid:
                    world.add_edge(tr.EdgeTransform(robot["room"], rid, Pose2.identity()))
                robot["room"] = rid
            elif d is not None and d.outcome == "ambiguous":
                outcome = "ambiguous"
            else:
                outcome = "new_room"
                rid = world.found(view, pts)
                if robot["room"] is not None:
                    world.add_edge(tr.EdgeTransform(robot["room"], rid, Pose2.identity()))
                robot["room"] = rid
        else:
            if odo_delta is not None:
                motion = tr.odometry_motion(odo_delta)
            elif robot["prev"] is not None and not kidnapped:
                dt = None
                motion = tr.scan_motion(robot["prev"], pts, dt_s=dt)
                stats["vo_fail"] += motion is None
                if motion is None:
                    motion = tr.bounded_motion(dt)
            hyps = [] if kidnapped else robot["hyps"]
            if kidnapped:
                robot["pending"] = []
            need = {h.room_id for h in hyps}
            for h in hyps:
                need |= {nb for nb, _ in tr.neighbours(world.edges, h.room_id)}
            models = {r: world.models[r] for r in need if r in world.models}
            res = tr.step(hyps, motion, pts, models, world.edges, serial=sent)
            if res is None:
                d = decide(world.models, pts, 0.7) if world.models else None
                from roomrec_core.recognize import Decision
                d = d or Decision("unrecognized", None, None)
                res = tr.step(hyps, motion, pts, models, world.edges, global_decision=d,
                              serial=sent)
            stats["r_" + res.reason] += 1
            if verbose and view.index in DEBUG:
                print("DEBUG", view.index, motion, [ (h.room_id, h.pose, h.share) for h in hyps], res.outcome, res.reason, res.room_id, res.pose, file=sys.stderr)
            outcome = res.outcome
            hyps_new = list(res.hypotheses)
            if res.outcome == "recognized" and res.merge_now:
                rid, pose = res.room_id, res.pose
                world.models[rid] = core_model.merge_scan(world.models[rid], pts, pose,
                                                          now_s=view.t_s, config=CFG)
                world.views[rid].append(view.index)
                world.kd.pop(rid, None)
                if res.new_edge is not None:
                    world.add_edge(res.new_edge)
                if res.confirm is not None:
                    # apply pending scans of this robot that agree (same room; the latest)
                    mine = [e for e in robot["pending"] if e[1] == res.confirm.lineage]
                    latest = mine[-1:] 
                    for pk, pl, pr, pp, ppts in robot["pending"]:
                        if any(e is (pk, pl, pr, pp, ppts) for e in ()) or (mine and (pk, pl) == latest[0][:2]) and pr in world.models:
                            world.models[pr] = core_model.merge_scan(
                                world.models[pr], ppts, pp, now_s=view.t_s, config=CFG)
                            world.views[pr].append(pk)
                            world.kd.pop(pr, None)
                            stats["pending_applied"] += 1
                            e_m, e_r = err(world, pr, pp, views[pk])
                            if e_m > MAX_M or e_r > MAX_RAD:
                                stats["pending_wrong"] += 1
                        else:
                            stats["pending_discarded"] += 1
                    robot["pending"] = []
            if res.outcome == "recognized":
                rid, pose = res.room_id, res.pose
            if res.found:
                nid = world.found(view, pts)
                hyps_new = [replace(h, room_id=nid) if h.room_id == -1 else h for h in hyps_new]
                world.add_edge(replace(res.new_edge, b=nid))
            if res.outcome == "new_room":
                rid = world.found(view, pts)
                hyps_new = [replace(h, room_id=rid) if h.room_id == -1 else h for h in hyps_new]
                if res.new_edge is not None:
                    world.add_edge(replace(res.new_edge, b=rid))
                robot["pending"] = []
            if res.outcome == "recognized" and not res.merge_now:
                world.models[rid] = world.models[rid]  # pending: nothing merged
            if res.outcome in ("ambiguous",) or (res.outcome == "recognized" and not res.merge_now):
                if res.lost:
                    robot["pending"] = []
                robot["pending"] += [(view.index, lin, r, p, pts) for lin, r, p in res.pending]
            robot["hyps"] = hyps_new
            robot["prev"] = pts
        # judge
        stats[outcome] += 1
        stats["in_map"] += in_map
        wrong = False
        if outcome == "recognized":
            e_m, e_r = err(world, rid, pose, view)
            wrong = e_m > MAX_M or e_r > MAX_RAD
            stats["wrong"] += wrong
            stats["rec_in_map"] += in_map and not wrong
            if verbose and wrong:
                print(f"  WRONG view {view.index} room {rid}: {e_m:.2f} m {math.degrees(e_r):.0f} deg"
                      f" {getattr(res, 'reason', '')}",
                      file=sys.stderr)
        if kidnaps and sent - kidnaps[-1]["start"] < 5:
            kd = kidnaps[-1]
            kd["inmap"] |= in_map
            if kd["ok"] is None and outcome == "recognized":
                kd["ok"] = not wrong
        prev_view = view
        idx += 1
        if sent % merge_every == 0:
            merge_job(world, robot, stats, views)
    stats["rooms"] = len(world.models)
    stats["edges"] = len(world.edges)
    secs = time.perf_counter() - t0
    kin = [kd for kd in kidnaps if kd["inmap"]]
    out = {
        "log": log.split("/")[-1].split("-corrected")[0],
        "scans": sent,
        "in_map": stats["in_map"],
        "rec_in_map": stats["rec_in_map"],
        "recall": stats["rec_in_map"] / max(stats["in_map"], 1),
        "wrong": stats["wrong"],
        "merges": stats["merges"],
        "false_merges": stats["false_merges"],
        "kidnaps_in_map": len(kin),
        "kidnap_ok": sum(1 for kd in kin if kd["ok"]),
        "secs": round(secs, 1),
    }
    out.update({k: v for k, v in stats.items() if k not in out})
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+")
    ap.add_argument("--mode", default="track")
    ap.add_argument("--odometry", action="store_true")
    ap.add_argument("--kidnap-every", type=int, default=0)
    ap.add_argument("-v", action="store_true")
    a = ap.parse_args()
    for log in a.logs:
        print(run(log, a.mode, a.odometry, a.kidnap_every, verbose=a.v), flush=True)
