#!/usr/bin/env python3
"""A second, independent client of the HI-SLAM services, written only against proto/hislam/v1/*.proto.

Why it exists: the C++ client (clients/hislam_client.cc) shares code with the servers (wire conversion,
image codec); this one shares nothing but the .proto files, so it checks that the public API is usable as
published. It needs python3-grpcio and python3-protobuf (Debian 12) and generates its Python stubs from the
.proto files with protoc and grpc_python_plugin (protobuf-compiler, protobuf-compiler-grpc) on first use.

Subcommands (the token comes from --token-file or $HISLAM_TOKEN):
  health                     grpc.health.v1.Health/Check of the server ("" = the whole server)
  run --dataset DIR --out O  streams a Replica-layout folder (results/frame*.jpg|png, calib.txt "fx fy cx cy",
                             optional groundtruth.txt for the timestamps) as the image files' own bytes,
                             then writes O/traj_full.txt, O/traj_kf.txt (TUM), O/mesh.ply and O/summary.json
  trajectory --session ID --out FILE, mesh --session ID --out FILE, close --session ID
"""

import argparse
import hashlib
import importlib
import json
import os
import queue
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PROTO_ROOT = os.path.normpath(os.path.join(HERE, "..", "..", "proto"))
PROTO_FILES = ["camera", "frame", "geometry", "map", "slam_service"]
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def load_stubs(proto_root, cache_dir):
    """Generates (once per content of the .proto files) and imports the Python modules of the public API.

    The modules go to cache_dir/<hash of the .proto files>, so that checkouts with different .proto files
    never share stubs; each is generated in a private folder and renamed into place, so that clients that
    start at the same time never import a half-written module."""
    sources = [os.path.join(proto_root, "hislam", "v1", name + ".proto") for name in PROTO_FILES]
    digest = hashlib.sha256()
    for path in sources:
        with open(path, "rb") as f:
            digest.update(f.read())
    final_dir = os.path.join(cache_dir, digest.hexdigest()[:16])
    if not os.path.isdir(final_dir):
        plugin = shutil.which("grpc_python_plugin")
        protoc = shutil.which("protoc")
        if plugin is None or protoc is None:
            sys.exit("hislam_client.py: protoc and grpc_python_plugin are needed "
                     "(apt-get install protobuf-compiler protobuf-compiler-grpc)")
        os.makedirs(cache_dir, exist_ok=True)
        work_dir = tempfile.mkdtemp(prefix="generating_", dir=cache_dir)
        try:
            command = [protoc, "-I", proto_root, "--python_out", work_dir, "--grpc_python_out", work_dir,
                       "--plugin=protoc-gen-grpc_python=" + plugin] + sources
            subprocess.run(command, check=True)
            for package in ("hislam", os.path.join("hislam", "v1")):
                open(os.path.join(work_dir, package, "__init__.py"), "a").close()
            try:
                os.rename(work_dir, final_dir)
            except OSError:
                if not os.path.isdir(final_dir):  # not another client's finished copy: a real error
                    raise
        finally:
            if os.path.isdir(work_dir):
                shutil.rmtree(work_dir, ignore_errors=True)
    sys.path.insert(0, final_dir)
    pb = importlib.import_module("hislam.v1.slam_service_pb2")
    frame_pb = importlib.import_module("hislam.v1.frame_pb2")
    grpc_stubs = importlib.import_module("hislam.v1.slam_service_pb2_grpc")
    return pb, frame_pb, grpc_stubs


def read_token(path):
    if path:
        with open(path) as f:
            return f.readline().strip()
    return os.environ.get("HISLAM_TOKEN", "").strip()


def make_channel(server, tls_ca):
    options = [("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
               ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES)]
    if tls_ca:
        with open(tls_ca, "rb") as f:
            credentials = grpc.ssl_channel_credentials(root_certificates=f.read())
        return grpc.secure_channel(server, credentials, options=options)
    return grpc.insecure_channel(server, options=options)


def image_size(data):
    """(width, height, format name) from a PNG or JPEG file's bytes, without decoding it."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        width, height = struct.unpack(">II", data[16:24])
        return width, height, "PNG"
    if data[:2] == b"\xff\xd8":
        at = 2
        while at + 9 < len(data):
            if data[at] != 0xFF:
                at += 1
                continue
            marker = data[at + 1]
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                at += 2
                continue
            length = struct.unpack(">H", data[at + 2:at + 4])[0]
            if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
                height, width = struct.unpack(">HH", data[at + 5:at + 9])
                return width, height, "JPEG"
            at += 2 + length
    raise ValueError("not a PNG or JPEG file")


def list_replica(dataset):
    results = os.path.join(dataset, "results")
    frames = sorted(name for name in os.listdir(results)
                    if name.startswith("frame") and name.lower().endswith((".jpg", ".jpeg", ".png")))
    if not frames:
        sys.exit("hislam_client.py: no results/frame*.jpg|png in " + dataset)
    with open(os.path.join(dataset, "calib.txt")) as f:
        fx, fy, cx, cy = [float(v) for v in f.read().split()[:4]]
    stamps = None
    truth = os.path.join(dataset, "groundtruth.txt")
    if os.path.exists(truth):
        with open(truth) as f:
            stamps = [float(line.split()[0]) for line in f if line.strip() and not line.startswith("#")]
        if len(stamps) != len(frames):
            stamps = None
    timestamps_ns = [round((stamps[i] if stamps else i / 30.0) * 1e9) for i in range(len(frames))]
    return [os.path.join(results, name) for name in frames], timestamps_ns, (fx, fy, cx, cy)


def write_tum(path, trajectory):
    with open(path, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        for pose in trajectory.poses:
            t, q = pose.world_from_camera.translation, pose.world_from_camera.rotation
            f.write("%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n" %
                    (pose.timestamp_ns * 1e-9, t.x, t.y, t.z, q.x, q.y, q.z, q.w))


def fetch_mesh(stub, pb, session_id, metadata, path):
    """Reassembles the streamed chunks and writes a binary PLY; returns (version, vertices, faces)."""
    positions, colors, faces = bytearray(), bytearray(), bytearray()
    header = None
    for chunk in stub.GetMesh(pb.GetMeshRequest(session_id=session_id), metadata=metadata, timeout=600):
        if header is None:
            header = chunk
        if chunk.vertex_offset * 12 != len(positions) or chunk.face_offset * 12 != len(faces):
            raise RuntimeError("mesh chunks out of order")
        positions += chunk.positions
        colors += chunk.colors
        faces += chunk.faces
    if header is None:
        raise RuntimeError("the server sent no mesh chunk")
    vertices, face_count = header.vertex_count, header.face_count
    if len(positions) != 12 * vertices or len(faces) != 12 * face_count:
        raise RuntimeError("mesh truncated: %d of %d vertices" % (len(positions) // 12, vertices))
    with_colors = header.has_colors and len(colors) == 3 * vertices
    with open(path, "wb") as f:
        f.write(b"ply\nformat binary_little_endian 1.0\n")
        f.write(b"element vertex %d\nproperty float x\nproperty float y\nproperty float z\n" % vertices)
        if with_colors:
            f.write(b"property uchar red\nproperty uchar green\nproperty uchar blue\n")
        f.write(b"element face %d\nproperty list uchar uint vertex_indices\nend_header\n" % face_count)
        for v in range(vertices):
            f.write(positions[12 * v:12 * v + 12])
            if with_colors:
                f.write(colors[3 * v:3 * v + 3])
        for k in range(face_count):
            f.write(b"\x03" + faces[12 * k:12 * k + 12])
    return header.mesh_version, vertices, face_count


def run(args, pb, frame_pb, stub, metadata):
    if args.stride < 1 or args.window < 1:
        sys.exit("hislam_client.py: --stride and --window must be >= 1")
    paths, timestamps_ns, (fx, fy, cx, cy) = list_replica(args.dataset)
    paths, timestamps_ns = paths[::args.stride], timestamps_ns[::args.stride]
    if args.max_frames > 0:
        paths, timestamps_ns = paths[:args.max_frames], timestamps_ns[:args.max_frames]
    with open(paths[0], "rb") as f:
        width, height, _ = image_size(f.read())
    request = pb.CreateSessionRequest()
    request.calibration.width, request.calibration.height = width, height
    intrinsics = request.calibration.intrinsics
    intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy = fx, fy, cx, cy
    if args.loop_closure is not None:
        request.loop_closure = args.loop_closure == "on"
    session = stub.CreateSession(request, metadata=metadata, timeout=30)
    try:
        return stream_and_fetch(args, pb, frame_pb, stub, metadata, session, paths, timestamps_ns)
    except BaseException:
        # A failed run gives its slot back at once instead of after the server's idle timeout.
        try:
            stub.CloseSession(pb.CloseSessionRequest(session_id=session.session_id), metadata=metadata, timeout=10)
        except grpc.RpcError:
            pass
        raise


def stream_and_fetch(args, pb, frame_pb, stub, metadata, session, paths, timestamps_ns):
    print("session %s tracking at %dx%d" % (session.session_id, session.tracking_calibration.width,
                                             session.tracking_calibration.height), flush=True)
    # At most `window` frames in flight: the generator waits for answers instead of queueing the sequence.
    credits = threading.Semaphore(args.window)
    formats = {"PNG": frame_pb.IMAGE_FORMAT_PNG, "JPEG": frame_pb.IMAGE_FORMAT_JPEG}

    def requests():
        for index, (path, stamp) in enumerate(zip(paths, timestamps_ns)):
            credits.acquire()
            with open(path, "rb") as f:
                data = f.read()
            w, h, kind = image_size(data)
            message = pb.FrameRequest(session_id=session.session_id)
            message.frame.index, message.frame.timestamp_ns = index, stamp
            message.frame.image.format = formats[kind]
            message.frame.image.width, message.frame.image.height = w, h
            message.frame.image.data = data
            yield message
        yield pb.FrameRequest(session_id=session.session_id, end_of_sequence=True)

    start = time.time()
    answered = rejected = keyframes = 0
    server_ms = 0.0
    finished = map_final = False
    # The whole stream's deadline: generous, but a stuck server does not hang the client for ever.
    for response in stub.StreamFrames(requests(), metadata=metadata, timeout=args.timeout):
        if response.finished:
            finished = True
            keyframes = response.num_keyframes  # after the end of the sequence (last keyframe, removals)
            map_final = response.map_final
            break
        credits.release()
        answered += 1
        server_ms += response.server_milliseconds
        if response.error:
            rejected += 1
            print("frame %d rejected: %s" % (response.frame_index, response.error), file=sys.stderr)
        else:
            keyframes = response.num_keyframes
        if answered % 10 == 0 or answered == len(paths):
            print("\r%d/%d frames, %d keyframes" % (answered, len(paths), keyframes), end="", flush=True)
    print()
    seconds = time.time() - start
    if not finished:
        sys.exit("hislam_client.py: the stream ended before the server finished the sequence")
    os.makedirs(args.out, exist_ok=True)
    full = stub.GetTrajectory(pb.GetTrajectoryRequest(session_id=session.session_id), metadata=metadata,
                              timeout=60)
    write_tum(os.path.join(args.out, "traj_full.txt"), full.trajectory)
    key = stub.GetTrajectory(pb.GetTrajectoryRequest(session_id=session.session_id, keyframes_only=True),
                             metadata=metadata, timeout=60)
    write_tum(os.path.join(args.out, "traj_kf.txt"), key.trajectory)
    summary = {"session_id": session.session_id, "frames_sent": len(paths), "frames_answered": answered,
               "frames_rejected": rejected, "keyframes": keyframes, "seconds": round(seconds, 3),
               "server_ms_per_frame": round(server_ms / max(answered, 1), 2),
               "trajectory_final": full.final, "trajectory_poses": len(full.trajectory.poses),
               "map_final": map_final}
    if not map_final:
        print("hislam_client.py: the mapper did not confirm the final map; the mesh may be older", file=sys.stderr)
    if not args.no_mesh:
        version, vertices, faces = fetch_mesh(stub, pb, session.session_id, metadata,
                                              os.path.join(args.out, "mesh.ply"))
        summary.update({"mesh_version": version, "mesh_vertices": vertices, "mesh_faces": faces})
    if not args.keep_session:
        stub.CloseSession(pb.CloseSessionRequest(session_id=session.session_id), metadata=metadata, timeout=30)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(json.dumps(summary))
    return 0 if rejected == 0 else 1


def health(args, channel, metadata):
    # grpc.health.v1 by hand: HealthCheckRequest {string service = 1}, HealthCheckResponse {enum status = 1}
    # (1 = SERVING, 2 = NOT_SERVING); no generated code needed.
    service = args.service.encode()
    if len(service) > 127:
        sys.exit("hislam_client.py: --service name too long")
    request = (b"\x0a" + bytes([len(service)]) + service) if service else b""
    check = channel.unary_unary("/grpc.health.v1.Health/Check", request_serializer=lambda b: b,
                                response_deserializer=lambda b: b)
    reply = check(request, metadata=metadata, timeout=10)
    status = reply[1] if len(reply) >= 2 and reply[0] == 0x08 else 0
    names = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}
    print(names.get(status, str(status)))
    return 0 if status == 1 else 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--token-file", default="")
    parser.add_argument("--tls-ca", default="", help="PEM roots: use TLS and check the server against them")
    parser.add_argument("--proto-root", default=DEFAULT_PROTO_ROOT)
    parser.add_argument("--stub-cache", default=os.path.join(tempfile.gettempdir(), "hislam_py_stubs_%d" % os.getuid()))
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run")
    run_parser.add_argument("--dataset", required=True)
    run_parser.add_argument("--out", required=True)
    run_parser.add_argument("--max-frames", type=int, default=-1)
    run_parser.add_argument("--stride", type=int, default=1)
    run_parser.add_argument("--window", type=int, default=8, help="frames in flight")
    run_parser.add_argument("--loop-closure", choices=["on", "off"])
    run_parser.add_argument("--no-mesh", action="store_true")
    run_parser.add_argument("--keep-session", action="store_true")
    run_parser.add_argument("--timeout", type=float, default=3600.0, help="seconds for the whole stream")
    health_parser = commands.add_parser("health")
    health_parser.add_argument("--service", default="")
    for name in ("trajectory", "mesh", "close"):
        sub = commands.add_parser(name)
        sub.add_argument("--session", required=True)
        if name != "close":
            sub.add_argument("--out", required=True)
    args = parser.parse_args()

    token = read_token(args.token_file)
    metadata = [("authorization", "Bearer " + token)] if token else []
    channel = make_channel(args.server, args.tls_ca)
    try:
        if args.command == "health":
            return health(args, channel, metadata)
        pb, frame_pb, grpc_stubs = load_stubs(args.proto_root, args.stub_cache)
        stub = grpc_stubs.SlamStub(channel)
        if args.command == "run":
            return run(args, pb, frame_pb, stub, metadata)
        if args.command == "trajectory":
            reply = stub.GetTrajectory(pb.GetTrajectoryRequest(session_id=args.session), metadata=metadata, timeout=60)
            write_tum(args.out, reply.trajectory)
            return 0
        if args.command == "mesh":
            print(fetch_mesh(stub, pb, args.session, metadata, args.out))
            return 0
        stub.CloseSession(pb.CloseSessionRequest(session_id=args.session), metadata=metadata, timeout=30)
        return 0
    except grpc.RpcError as error:
        print("hislam_client.py: %s: %s" % (error.code().name, error.details()), file=sys.stderr)
        return 2
    except (OSError, RuntimeError, ValueError) as error:
        print("hislam_client.py: %s" % error, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
