import json, hashlib, os, sys
# Usage: compare.py OLD_DIR NEW_DIR (each holding one trial's JSON per file).
old, new = sys.argv[1], sys.argv[2]
names = sorted(f for f in os.listdir(old) if f.endswith('.json'))
same = 0
rows = []
for f in names:
    def canon(d):
        t = open(os.path.join(d, f)).read()
        j = json.loads(t); j.pop('wall_time_s', None)
        return json.dumps(j, sort_keys=True)
    a, b = canon(old), canon(new)
    h = hashlib.sha256(b.encode()).hexdigest()[:16]
    ok = a == b
    same += ok
    j = json.loads(b)
    rows.append((f[:-5], j['outcome'], j.get('cause') or '', round(j['drilling_time_s'], 1), h, ok))
for r in rows: print(*r, sep=' | ')
print(f"{same} of {len(names)} identical")
