"""The rosbag2 folder (ros2/bag.py), read back with a second library.

rosbags writes the folder; here the MCAP file is read with mcap and
mcap-ros2-support (their own CDR decoder, built from the schema text in the
file) and metadata.yaml with PyYAML.  The plan is the ROS map
../shared/benchmarks/indoor_real.yaml planned at --cell-size 0.5.
"""
from __future__ import annotations

import copy
import math

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros2_reference import (
    CELL_M,
    DDS_NAMES,
    INDOOR,
    JAZZY_RIHS01,
    footprint_free,
    indoor_pixels,
    pixel_free,
    same_angle,
    yaw_of,
)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from outputs.waypoints import nav_path, waypoints
from ros2.bag import write_rosbag
from stc.maps import load_map, random_starts

pytestmark = pytest.mark.skipif(not INDOOR.exists(), reason="shared benchmarks not found")

PATH, GRID, POSE = "nav_msgs/msg/Path", "nav_msgs/msg/OccupancyGrid", "geometry_msgs/msg/PoseStamped"


@pytest.fixture(scope="module")
def plan():
    gm = load_map(str(INDOOR), cell_size=CELL_M)
    return plan_in_process(gm, random_starts(gm, 8, 1), RunConfig(improve=True)).plan


def timeline_of(plan):
    """One pose per path cell, 1 s apart, robots staggered by 0.25 s."""
    return [(k + 0.25 * r["id"], r["id"], c[0], c[1])
            for r in plan["robots"] for k, c in enumerate(r["path"])]


def read_bag(bag):
    """metadata.yaml, and per topic: the (log_time, decoded message) list, schema, channel."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics: dict[str, list] = {}
    schemas, channels = {}, {}
    for rel in meta["relative_file_paths"]:
        with open(bag / rel, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                topics.setdefault(channel.topic, []).append((message.log_time, decoded))
                schemas[channel.topic] = schema
                channels[channel.topic] = channel
    return meta, topics, schemas, channels


def rihs01_of_schema(schema) -> str:
    """RIHS01 of the ros2msg definitions stored in the file (a fresh, empty typestore)."""
    blocks = schema.data.decode().split("\n" + "=" * 80 + "\n")
    types = get_types_from_msg(blocks[0], schema.name)
    for block in blocks[1:]:
        head, _, body = block.partition("\n")
        assert head.startswith("MSG: ")
        pkg, name = head[5:].split("/")
        types.update(get_types_from_msg(body, f"{pkg}/msg/{name}"))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store.hash_rihs01(schema.name)


@pytest.fixture(scope="module")
def bag(plan, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    path = write_rosbag(plan, out, timeline_of(plan))
    assert path == out / "rosbag2"
    return path


def test_metadata_is_what_ros2_bag_reads(plan, bag):
    meta, topics, _, _ = read_bag(bag)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert all((bag / rel).is_file() and rel.endswith(".mcap") for rel in meta["relative_file_paths"])
    robots = [r for r in plan["robots"] if r["path"]]
    assert len(robots) == 8
    expected = {"/map": (GRID, 1)}
    for r in robots:
        expected[f"/robot_{r['id']}/plan"] = (PATH, 1)
        expected[f"/robot_{r['id']}/pose"] = (POSE, len(r["path"]))
    listed = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(listed) == set(expected) == set(topics)
    for name, (typename, count) in expected.items():
        tm = listed[name]["topic_metadata"]
        assert tm["type"] == typename and tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == JAZZY_RIHS01[typename]
        assert listed[name]["message_count"] == count == len(topics[name])
        (qos,) = tm["offered_qos_profiles"]
        assert qos["reliability"] == "reliable"
        # latched like map_server's /map, so `ros2 bag play` serves late subscribers
        assert qos["durability"] == ("volatile" if name.endswith("/pose") else "transient_local")
    assert meta["message_count"] == sum(c for _, c in expected.values())
    last = max(len(r["path"]) - 1 + 0.25 * r["id"] for r in robots)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0
    assert meta["duration"]["nanoseconds"] == round(last * 1e9)


def test_types_are_jazzy(bag):
    _, _, schemas, channels = read_bag(bag)
    for topic, schema in schemas.items():
        assert schema.encoding == "ros2msg" and channels[topic].message_encoding == "cdr"
        # the definitions in the file hash to the published Jazzy values
        assert rihs01_of_schema(schema) == JAZZY_RIHS01[schema.name]
    assert {s.name for s in schemas.values()} == set(JAZZY_RIHS01)


def test_map_is_the_planning_grid_in_the_ros_frame(plan, bag):
    _, topics, _, _ = read_bag(bag)
    ((t, grid),) = topics["/map"]
    assert t == 0 and grid.header.frame_id == "map"
    m = plan["map"]
    info = grid.info
    assert (info.width, info.height) == (m["cols"], m["rows"]) == (56, 46)
    assert math.isclose(info.resolution, CELL_M, rel_tol=1e-7)  # float32 in the message
    _, _, origin = indoor_pixels()
    assert (info.origin.position.x, info.origin.position.y) == origin
    assert same_angle(yaw_of(info.origin.orientation), 0.0)
    data = list(grid.data)
    assert len(data) == info.width * info.height and set(data) <= {0, 100}
    n_free = 0
    for j in range(info.height):          # OccupancyGrid rows go up from the origin
        for i in range(info.width):
            free = data[j * info.width + i] == 0
            assert free == (m["grid"][m["rows"] - 1 - j][i] == ".")
            if free:
                n_free += 1
                # a free cell of the map lies wholly on free pixels of the ROS map
                x = origin[0] + (i + 0.5) * info.resolution
                y = origin[1] + (j + 0.5) * info.resolution
                assert footprint_free(x, y, CELL_M / 2)
    assert n_free == sum(row.count(".") for row in m["grid"]) > 0


def test_plans_are_the_paths_on_free_pixels(plan, bag):
    _, topics, _, _ = read_bag(bag)
    wps = waypoints(plan)  # the points of paths.csv
    assert len(wps) == 8
    for rid, pts in wps.items():
        ((t, path),) = topics[f"/robot_{rid}/plan"]
        assert t == 0 and path.header.frame_id == "map"
        assert len(path.poses) == len(pts) == len(plan["robots"][rid]["path"])
        ref = nav_path(pts)["poses"]  # the headings of nav_paths/*.json
        for ps, (x, y), r in zip(path.poses, pts, ref):
            assert ps.header.frame_id == "map"
            assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == (x, y, 0.0)
            q = r["pose"]["orientation"]
            assert same_angle(yaw_of(ps.pose.orientation), math.atan2(q["z"], q["w"]) * 2)
            assert pixel_free(x, y)  # the pixel under the waypoint
            assert footprint_free(x, y, CELL_M / 2)  # and the robot's whole cell


def test_poses_follow_the_timeline(plan, bag):
    _, topics, _, _ = read_bag(bag)
    wps = waypoints(plan)
    for rid, pts in wps.items():
        poses = topics[f"/robot_{rid}/pose"]
        assert len(poses) == len(pts) == len(plan["robots"][rid]["path"])
        for k, ((t, ps), (x, y)) in enumerate(zip(poses, pts)):
            stamp = round((k + 0.25 * rid) * 1e9)
            assert t == stamp
            assert ps.header.stamp.sec * 10**9 + ps.header.stamp.nanosec == stamp
            assert ps.header.frame_id == "map"
            assert (ps.pose.position.x, ps.pose.position.y) == (x, y)
            if k + 1 < len(pts):
                nx, ny = pts[k + 1]
                assert same_angle(yaw_of(ps.pose.orientation), math.atan2(ny - y, nx - x))


def test_a_waiting_robot_keeps_its_heading(plan, tmp_path):
    r, c = plan["robots"][0]["path"][0]
    row = plan["map"]["grid"][r]
    assert row[c + 1] == "." and plan["map"]["grid"][r - 1][c + 1] == "."
    # waits at [r, c], steps east, waits, steps north, stays
    tl = [(0, 0, r, c), (1, 0, r, c), (2, 0, r, c + 1), (3.5, 0, r, c + 1), (4, 0, r - 1, c + 1),
          (5, 0, r - 1, c + 1)]
    _, topics, _, _ = read_bag(write_rosbag(plan, tmp_path, tl))
    poses = topics["/robot_0/pose"]
    yaws = [yaw_of(ps.pose.orientation) for _, ps in poses]
    east, north = 0.0, math.pi / 2
    for got, want in zip(yaws, [east, east, north, north, north, north]):
        assert same_angle(got, want)
    assert [t for t, _ in poses] == [0, 10**9, 2 * 10**9, 3_500_000_000, 4 * 10**9, 5 * 10**9]
    assert set(topics) == {"/map", "/robot_0/pose"} | {f"/robot_{i}/plan" for i in range(8)}


def test_rewriting_replaces_the_bag_and_spares_other_folders(plan, tmp_path):
    write_rosbag(plan, tmp_path, timeline_of(plan))
    again = copy.deepcopy(plan)
    again["robots"][3]["alive"] = False  # a robot that dropped out has no plan topic
    again["robots"][3]["path"] = []
    meta, topics, _, _ = read_bag(write_rosbag(again, tmp_path))
    assert set(topics) == {"/map"} | {f"/robot_{i}/plan" for i in range(8) if i != 3}
    assert meta["message_count"] == 8
    other = tmp_path / "elsewhere"
    (other / "rosbag2").mkdir(parents=True)
    (other / "rosbag2" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError):
        write_rosbag(plan, other)
    assert (other / "rosbag2" / "notes.txt").read_text() == "mine"


def test_plan_without_metric_frame_gets_one_metre_cells(tmp_path):
    gm = load_map("office")
    plan = plan_in_process(gm, [(1, 1), (38, 38)], RunConfig()).plan
    assert plan["map"]["resolution_m"] is None and plan["map"]["origin_m"] is None
    _, topics, _, _ = read_bag(write_rosbag(plan, tmp_path))
    ((_, grid),) = topics["/map"]
    assert grid.info.resolution == 1.0
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (0.0, 0.0)
    rows = plan["map"]["rows"]
    for rob in plan["robots"]:
        ((_, path),) = topics[f"/robot_{rob['id']}/plan"]
        got = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
        assert got == [(c + 0.5, rows - 1 - r + 0.5) for r, c in rob["path"]]


@pytest.mark.parametrize("entry, what", [
    ((-1.0, 0, 5, 5), "time"), ((math.nan, 0, 5, 5), "time"), ((0.0, 0, 999, 5), "off the"),
    ((0.0, -2, 5, 5), "negative"), ((0.0, 0, 5), "expected"), (("soon", 0, 5, 5), "expected"),
])
def test_bad_timeline_entries_are_refused(plan, tmp_path, entry, what):
    with pytest.raises(ValueError, match=what):
        write_rosbag(plan, tmp_path, [(0.0, 0, *plan["robots"][0]["path"][0]), entry])
    assert not (tmp_path / "rosbag2").exists()


def test_dds_names_and_hashes_of_the_typestore_are_jazzy():
    from ros2.rmw_zenoh import dds_type_name, type_hash

    for typename, h in JAZZY_RIHS01.items():
        assert type_hash(typename) == h
        assert dds_type_name(typename) == DDS_NAMES[typename]
