#!/bin/bash
# Does this VM give two independent single-threaded processes twice the rate of one?
B=${SUDAV:-target/release/sudav}
for r in 1 2 3 4 5; do
  solo=$($B bench --json --sections features --threads 1 --runs 1 --warmup 0 | python3 -c "import json,sys;print(json.load(sys.stdin)['features_fps_1t']['mean'])")
  $B bench --json --sections features --threads 1 --runs 1 --warmup 0 > /tmp/pa.json & 
  $B bench --json --sections features --threads 1 --runs 1 --warmup 0 > /tmp/pb.json
  wait
  a=$(python3 -c "import json;print(json.load(open('/tmp/pa.json'))['features_fps_1t']['mean'])")
  b=$(python3 -c "import json;print(json.load(open('/tmp/pb.json'))['features_fps_1t']['mean'])")
  mt=$($B bench --json --sections features --runs 1 --warmup 0 | python3 -c "import json,sys;j=json.load(sys.stdin);print(j['features_fps_1t']['mean'], j['features_fps_mt']['mean'], j['features_fps_mt']['mean']/j['features_fps_1t']['mean'])")
  python3 -c "print('run $r solo %.0f  pair %.0f + %.0f = %.2fx solo | in-process 1t mt ratio: $mt' % ($solo, $a, $b, ($a+$b)/$solo))"
done
