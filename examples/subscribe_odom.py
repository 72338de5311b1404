import json, sys
import zenoh

endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"
conf = zenoh.Config()
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    subscriber = session.declare_subscriber("conav/chair1/state/odom")
    for sample in subscriber:
        odom = json.loads(sample.payload.to_bytes())
        print(f'{odom["stamp"]:.2f} s  x={odom["pose"]["x"]:.2f} m  v={odom["twist"]["v"]:.2f} m/s', flush=True)
