import math, json
a=6378137.0; f=1/298.257223563; e2=f*(2-f)
lat0,lon0=32.7157,-117.1611
phi=math.radians(lat0)
N=a/math.sqrt(1-e2*math.sin(phi)**2); M=a*(1-e2)/(1-e2*math.sin(phi)**2)**1.5
def c(x,y):
    north=-(y+0.5)*20; east=(x+0.5)*20
    return [round(lat0+math.degrees(north/M),7), round(lon0+math.degrees(east/(N*math.cos(phi))),7)]
HOME=c(2,15)+[20.0]
ROUTE=[(2,13),(0,13),(0,7),(11,7)]
BLOCKED=c(14,2)

def item(cmd, lat, lon, alt, frame=3, params=(0,0,0,0)):
    return {"type":"SimpleItem","command":cmd,"frame":frame,"autoContinue":True,"params":list(params)+[lat,lon,alt]}

def plan(items, fence=None, rally=None, filetype="Plan", circles=None):
    v={"fileType":filetype,"version":1,"groundStation":"corpus","mission":{"version":2,"firmwareType":12,"vehicleType":2,"cruiseSpeed":5,"hoverSpeed":5,"plannedHomePosition":HOME,"items":items},
       "geoFence":{"version":2,"polygons":fence or [],"circles":circles or []},"rallyPoints":{"version":2,"points":rally or []}}
    return json.dumps(v)

def good_items(extra=None, at=None):
    # param2 2 m: PX4 turns within it of each waypoint (0 would be NAV_ACC_RAD, 10 m, half a cell here).
    its=[item(22,*c(2,15),30.0)]+[item(16,*c(x,y),30.0,params=(0,2,0,0)) for x,y in ROUTE]+[item(21,*c(11,7),0.0)]
    if extra is not None:
        its.insert(at if at is not None else 2, extra)
    return its

cases=[]
def case(name, args, exit, words, files=None, hexfiles=None):
    cases.append(dict(name=name,args=args,exit=exit,words=words,files=files or {},hex=hexfiles or {}))

D="{demo}"; S="{small}"
def P(*a): return ["plan","--map"]+list(a)
def U(*a): return ["upload","--link","{link}"]+list(a)

# ---- maps ----
m=lambda d: json.dumps(d)
base=dict(width=3,height=2,cell_size_m=10.0,origin=dict(lat=47.0,lon=8.0),flight_alt_m=30.0,risk=[[0,0,0],[0,0.5,0]])
def mapcase(name, mut, words, drop=None):
    d=json.loads(json.dumps(base)); mut(d)
    if drop: del d[drop]
    case("map: "+name, P("{tmp}/m.json","--from","0,0","--to","2,0"), 2, words, files={"m.json":m(d)})
case("map: not JSON", P("{tmp}/m.json","--from","0,0","--to","1,0"), 2, ["m.json","invalid JSON","line 1"], files={"m.json":"{\"width\": 3,"})
mapcase("risk above 1", lambda d: d["risk"][1].__setitem__(2,1.5), ["m.json","risk","1.5"])
mapcase("negative risk", lambda d: d["risk"][0].__setitem__(1,-0.2), ["m.json","risk","-0.2"])
mapcase("risk is a string", lambda d: d["risk"][0].__setitem__(1,"low"), ["m.json","risk"])
mapcase("short row", lambda d: d["risk"][1].pop(), ["m.json","row 1"])
mapcase("width zero", lambda d: d.update(width=0), ["m.json","width"])
mapcase("height disagrees with rows", lambda d: d.update(height=3), ["m.json","height"])
mapcase("no risk field", lambda d: None, ["m.json","risk"], drop="risk")
mapcase("cell size zero", lambda d: d.update(cell_size_m=0), ["m.json","cell_size_m"])
mapcase("cell size negative", lambda d: d.update(cell_size_m=-5), ["m.json","cell_size_m"])
mapcase("cell size 1e9 m", lambda d: d.update(cell_size_m=1e9), ["m.json","cell_size_m","1000"])
mapcase("latitude 91", lambda d: d["origin"].update(lat=91), ["m.json","origin"])
mapcase("latitude 86 (polar: one policy for every format, GeoTIFF's too)", lambda d: d["origin"].update(lat=86), ["m.json","origin","85"])
mapcase("reaches past 85 S at its corner", lambda d: d.update(cell_size_m=1000.0, origin=dict(lat=-84.995,lon=8.0)), ["m.json","origin","corner","85"])
case("map: a key given twice", P("{tmp}/m.json","--from","0,0","--to","2,0"), 2, ["m.json","line 1","cell_size_m","twice"],
     files={"m.json":m(base)[:-1]+', "cell_size_m": 1000.0}'})
mapcase("longitude a string", lambda d: d["origin"].update(lon="8E"), ["m.json","origin"])
mapcase("unknown field", lambda d: d.update(colour="red"), ["m.json","colour"])
mapcase("flight altitude negative", lambda d: d.update(flight_alt_m=-10), ["m.json","flight_alt_m"])
mapcase("huge width", lambda d: d.update(width=10**9), ["m.json","width"])
case("map: unknown extension", P("{tmp}/m.csv","--from","0,0","--to","1,0"), 2, ["m.csv","format"], files={"m.csv":"0,0\n"})
case("map: missing file", P("{tmp}/none.json","--from","0,0","--to","1,0"), 2, ["none.json","No such file"])
case("map: a directory", P("{tmp}","--from","0,0","--to","1,0"), 2, ["not a regular file"])
case("map: /dev/zero", P("/dev/zero","--from","0,0","--to","1,0"), 2, ["/dev/zero","not a regular file"])
case("map: empty file", P("{tmp}/m.json","--from","0,0","--to","1,0"), 2, ["m.json","JSON"], files={"m.json":""})
case("map: invalid UTF-8", P("{tmp}/m.json","--from","0,0","--to","1,0"), 2, ["m.json"], hexfiles={"m.json":"7b22776964746822ff3a20337d"})
case("npy: 3-D array", P("{root}/tests/fixtures/small-3d.npy","--from","0,0","--to","1,0"), 2, ["small-3d.npy"])
case("npy: NaN risk", P("{root}/tests/fixtures/small-nan.npy","--from","0,0","--to","1,0"), 2, ["small-nan.npy","NaN"])
case("npy: integer dtype", P("{root}/tests/fixtures/small-int.npy","--from","0,0","--to","1,0"), 2, ["small-int.npy"])
case("npy: truncated header", P("{tmp}/m.npy","--from","0,0","--to","1,0"), 2, ["m.npy"], hexfiles={"m.npy":"934e554d5059010076007b276465"})
case("npy: not npy at all", P("{tmp}/m.npy","--from","0,0","--to","1,0"), 2, ["m.npy"], files={"m.npy":"hello world, not an array"})
# ---- fences ----
def fence_map(geofence):
    d=json.loads(json.dumps(base)); d["width"]=6; d["height"]=6; d["risk"]=[[0]*6 for _ in range(6)]; d["geofence"]=geofence
    return m(d)
def ll(x,y):
    # 10 m cells at 47N 8E, flat approximation good to millimetres here
    phi=math.radians(47.0); Nn=a/math.sqrt(1-e2*math.sin(phi)**2); Mm=a*(1-e2)/(1-e2*math.sin(phi)**2)**1.5
    return [round(8.0+math.degrees(x*10/(Nn*math.cos(phi))),8), round(47.0-math.degrees(y*10/Mm),8)]
def gj(role, rings, extra=None):
    fc={"type":"FeatureCollection","features":[{"type":"Feature","properties":{"fence":role},"geometry":{"type":"Polygon","coordinates":[[ll(*p) for p in r+[r[0]]] for r in rings]}}]}
    if extra: fc.update(extra)
    return fc
sq=lambda x0,y0,x1,y1: [(x0,y0),(x1,y0),(x1,y1),(x0,y1)]
def fencecase(name, fence, words, exit=2, args=None):
    case("fence: "+name, args or P("{tmp}/m.json","--from","0,0","--to","5,5"), exit, words, files={"m.json":fence_map(fence)})
fencecase("self-intersecting inclusion", gj("inclusion",[[(0,0),(6,6),(6,0),(0,6)]]), ["m.json","geofence","self-intersection","crosses edge"])
case("fence: a key given twice in a GeoJSON feature", P("{tmp}/m.json","--from","0,0","--to","5,5"), 2, ["m.json","fence","twice"],
     files={"m.json":fence_map(gj("inclusion",[sq(-0.5,-0.5,6.5,6.5)])).replace('"fence": "inclusion"','"fence": "inclusion", "fence": "exclusion"')})
fencecase("foreign crs", gj("inclusion",[sq(0,0,6,6)],{"crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:EPSG::3857"}}}), ["m.json","crs","WGS84"])
fencecase("vertex far off the map", gj("exclusion",[sq(2,2,40,3)]), ["m.json","outside the map"])
fencecase("hole outside its polygon", gj("exclusion",[sq(1,1,2,2),sq(4,4,5,5)]), ["m.json","not a valid polygon"])
fencecase("LineString geometry", {"type":"FeatureCollection","features":[{"type":"Feature","properties":{"fence":"inclusion"},"geometry":{"type":"LineString","coordinates":[ll(0,0),ll(1,1)]}}]}, ["m.json","Polygon"])
fencecase("no fence role", {"type":"FeatureCollection","features":[{"type":"Feature","properties":{},"geometry":{"type":"Polygon","coordinates":[[ll(0,0),ll(1,0),ll(1,1),ll(0,0)]]}}]}, ["m.json","properties"])
fencecase("two vertices", {"inclusion":[{"lat":47.0,"lon":8.0},{"lat":46.9999,"lon":8.0001}]}, ["m.json","3 distinct vertices"])
fencecase("latitude out of range", {"inclusion":[{"lat":147.0,"lon":8.0},{"lat":47,"lon":8.001},{"lat":46.999,"lon":8.0}]}, ["m.json","latitude"])
fencecase("unknown key", {"inclusion":None,"zones":[]}, ["m.json","zones"])
fencecase("not GeoJSON", {"type":"Topology","objects":{}}, ["m.json","GeoJSON"])
# the inclusion hole blocks the goal; the exclusion hole makes a blocked goal flyable
fencecase("inclusion hole over the goal", gj("inclusion",[sq(-0.5,-0.5,6.5,6.5),sq(4.5,4.5,5.9,5.9)]), ["goal cell 5,5 is blocked"])
fencecase("exclusion hole: the goal in the hole is not blocked (the zone encloses it: no route, exit 3)", gj("exclusion",[sq(3.5,3.5,6.4,6.4),sq(4.1,4.1,6.2,6.2)]), ["no feasible route from 0,0 to 5,5","at any threshold","wall the goal off"], exit=3, args=P("{tmp}/m.json","--from","0,0","--to","5,5"))
# ---- flags ----
case("flag: threshold 0", P(D,"--from","2,15","--to","11,7","--threshold","0"), 2, ["--threshold","(0, 1]"])
case("flag: threshold NaN", P(D,"--from","2,15","--to","11,7","--threshold","NaN"), 2, ["--threshold"])
case("flag: threshold 1.5", P(D,"--from","2,15","--to","11,7","--threshold","1.5"), 2, ["--threshold"])
case("flag: focal-w 0.5", P(D,"--from","2,15","--to","11,7","--focal-w","0.5"), 2, ["--focal-w",">= 1"])
case("flag: focal-w inf", P(D,"--from","2,15","--to","11,7","--focal-w","inf"), 2, ["--focal-w"])
case("flag: unknown heuristic", P(D,"--from","2,15","--to","11,7","--heuristic","magic"), 2, ["--heuristic","magic","exact"])
case("flag: unknown search", P(D,"--from","2,15","--to","11,7","--search","dijkstra"), 2, ["--search","dijkstra"])
case("flag: cell with a semicolon", P(D,"--from","2;15","--to","11,7"), 2, ["2;15","column,row"])
case("flag: negative cell", P(D,"--from","-1,15","--to","11,7"), 2, ["-1"])
case("flag: start off the map", P(D,"--from","20,15","--to","11,7"), 2, ["demo.json","start","20,15","outside"])
case("flag: goal blocked", P(D,"--from","2,15","--to","14,2"), 2, ["demo.json","goal cell 14,2 is blocked"])
case("flag: origin latitude 95", P(D,"--from","2,15","--to","11,7","--origin","95,8"), 2, ["--origin","latitude"])
case("flag: cell size 0", P(D,"--from","2,15","--to","11,7","--cell-size","0"), 2, ["cell"])
case("flag: ort threads 0", ["--ort-threads","0","plan","--map",D,"--from","2,15","--to","11,7"], 2, ["--ort-threads"])
case("flag: --model missing", ["--model","{tmp}/none.onnx","plan","--map",D,"--from","2,15","--to","11,7"], 2, ["--model","none.onnx"])
case("flag: eval tasks 0", ["eval","--maps",D,"--tasks","0"], 2, ["--tasks"])
case("flag: eval glob matches nothing", ["eval","--maps","{tmp}/*.json","--tasks","1"], 2, ["matches no file"])
case("flag: replay threshold 0", ["replay","{tmp}/x.tlog","--threshold","0"], 2, ["--threshold"], files={"x.tlog":""})
case("valid: plan on the demo map", P(D,"--from","2,15","--to","11,7"), 0, ["route: 21 moves"])
case("valid: infeasible at threshold 1", P(D,"--from","2,15","--to","11,7","--threshold","1"), 3, [])
case("valid: asd-paper with manhattan", P(D,"--from","2,15","--to","11,7","--search","asd-paper","--heuristic","manhattan"), 0, ["route:"])
case("eval: task file not JSON", ["eval","--task-file","{tmp}/t.jsonl"], 2, ["t.jsonl","line 1","not JSON"], files={"t.jsonl":"start=1\n"})
case("eval: a key given twice", ["eval","--task-file","{tmp}/t.jsonl"], 2, ["t.jsonl","line 1","start","twice"], files={"t.jsonl":'{"start": [0, 0], "start": [1, 0], "goal": [1, 0]}\n'})
case("eval: task without its map", ["eval","--task-file","{tmp}/t.jsonl"], 2, ["t.jsonl","line 1","map"], files={"t.jsonl":'{"start": [0, 0], "goal": [1, 0]}\n'})
case("eval: task start not a cell", ["eval","--task-file","{tmp}/t.jsonl"], 2, ["t.jsonl","start","[x, y]"], files={"t.jsonl":'{"map": "{demo}", "start": "2,15", "goal": [11, 7]}\n'})
case("eval: repeat 0", ["eval","--maps",D,"--repeat","0"], 2, ["--repeat"])
# ---- upload flags (mock must stay unchanged) ----
R=["--map",D,"--from","2,15","--to","11,7"]
case("upload: threshold 0", U(*R,"--threshold","0"), 2, ["--threshold"])
case("upload: altitude NaN", U(*R,"--alt","NaN"), 2, ["--alt"])
case("upload: altitude negative", U(*R,"--alt=-5"), 2, ["--alt","above home"])
case("upload: altitude above the ceiling", U(*R,"--alt","500"), 2, ["--alt","120"])
case("upload: speed 0", U(*R,"--speed","0"), 2, ["--speed"])
case("upload: speed inf", U(*R,"--speed","inf"), 2, ["--speed"])
case("upload: max-alt NaN", U(*R,"--max-alt","NaN"), 2, ["--max-alt"])
case("upload: focal-w 0", U(*R,"--focal-w","0"), 2, ["--focal-w"])
case("upload: npy without origin", U("--map","{root}/tests/fixtures/small-f8.npy","--from","0,0","--to","1,0"), 2, ["small-f8.npy","georeference","--origin"])
case("upload: neither plan nor map", U(), 2, ["--plan","--map"])
case("upload: goal blocked", U("--map",D,"--from","2,15","--to","14,2"), 2, ["goal cell 14,2 is blocked"])
case("upload: infeasible", U(*R,"--threshold","1"), 3, ["no feasible route","the safest route keeps 0.904505","nothing uploaded"])
case("upload: allow-peer on udpout", U(*R,"--allow-peer","127.0.0.1"), 2, ["--allow-peer","udpin"])
case("upload: allow-peer not an address", U(*R,"--allow-peer","ground-station"), 2, ["ground-station","IP"])
case("upload: bad link address", ["upload","--link","udpout:no-such-host.invalid:1","--map",D,"--from","2,15","--to","11,7"], 2, ["cannot open"])
case("upload: unknown link scheme", ["upload","--link","carrier-pigeon:1","--map",D,"--from","2,15","--to","11,7"], 2, ["--link","carrier-pigeon:1","schemes"])
case("upload: signing key of 5 bytes", U(*R,"--signing-key","{tmp}/k"), 2, ["signing key","32"], files={"k":"short"})
case("upload: signing key not hex", U(*R,"--signing-key","{tmp}/k"), 2, ["hex"], files={"k":"zz"*32})
case("upload: signing key of non-ASCII text", U(*R,"--signing-key","{tmp}/k"), 2, ["signing key","hex"], hexfiles={"k":"c3a9"*32})
case("upload: signing key of zeros", U(*R,"--signing-key","{tmp}/k"), 2, ["signing key","zeros"], files={"k":"00"*32})
case("upload: signing key of 32 hex characters", U(*R,"--signing-key","{tmp}/k"), 2, ["signing key","64 hex digits"], files={"k":"ab"*16})
case("upload: --timeout-ms 0 (refused as the daemon's link.timeout_ms = 0 is)", U(*R,"--timeout-ms","0"), 2, ["--timeout-ms","positive"])
case("upload: --system-id 0", U(*R,"--system-id","0"), 2, ["--system-id","broadcast"])
case("upload: signing key missing", U(*R,"--signing-key","{tmp}/nokey"), 2, ["nokey"])
# ---- plan files (mock must stay unchanged) ----
def plancase(name, text, words, extra=(), ext="plan", withmap=True, exit=2):
    args=U("--plan","{tmp}/p."+ext,*(["--map",D] if withmap else []),*extra)
    case("plan file: "+name, args, exit, words, files={"p."+ext:text})
bl=BLOCKED
plancase("waypoint in a no-fly cell", plan(good_items(item(16,*bl,30.0))), ["blocked"])
plancase("spline waypoint", plan(good_items(item(82,*bl,30.0))), ["mission item 2 (NAV_SPLINE_WAYPOINT)","spline waypoints are refused"])
plancase("loiter unlimited in a no-fly cell", plan(good_items(item(17,*bl,30.0))), ["blocked"])
plancase("terrain-frame (10) waypoint in a no-fly cell", plan(good_items(item(16,*bl,30.0,frame=10))), ["blocked"])
plancase("land in a no-fly cell", plan(good_items(item(21,*bl,0.0))), ["blocked"])
plancase("NaN latitude (null)", plan(good_items(item(16,None,c(0,13)[1],30.0))), ["p.plan","mission.items[2].params[4]","latitude"])
plancase("latitude 0 on a map far away", plan(good_items(item(16,0.0,c(0,13)[1],30.0))), ["mission item 2 lies outside the map"])
plancase("altitude null (NaN)", plan(good_items(item(16,*c(0,13),None))), ["altitude"])
plancase("altitude negative", plan(good_items(item(16,*c(0,13),-20.0))), ["altitude"])
plancase("altitude 1000 m", plan(good_items(item(16,*c(0,13),1000.0))), ["altitude","120"])
plancase("change speed NaN", plan(good_items(item(178,0,0,0,frame=2,params=(1,None,-1,0)))), ["speed"])
plancase("change speed negative", plan(good_items(item(178,0,0,0,frame=2,params=(1,-5,-1,0)))), ["speed"])
plancase("command riskplan does not know", plan(good_items(item(31000,*c(0,13),30.0))), ["31000"])
plancase("command number past 65535", plan(good_items(item(70000,*c(0,13),30.0))), ["p.plan","mission.items[2].command","70000"])
plancase("frame number past 255", plan(good_items(item(16,*c(0,13),30.0,frame=300))), ["p.plan","mission.items[2].frame","300"])
plancase("WPL: command number past 65535", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t32.71\t-117.16\t20\t1\n1\t0\t3\t70000\t0\t0\t0\t0\t32.71\t-117.16\t30\t1\n", ["p.waypoints","line 3","70000"], ext="waypoints")
plancase("empty mission", plan([]), ["empty","clear"])
plancase("not a plan", plan(good_items(), filetype="Mission"), ["p.plan","fileType"])
plancase("complex item", json.dumps({"fileType":"Plan","mission":{"items":[{"type":"ComplexItem","complexItemType":"survey"}]}}), ["p.plan","ComplexItem"])
plancase("six params", plan([dict(item(16,*c(0,13),30.0), params=[0,0,0,0,1,2])]), ["p.plan","7 values"])
plancase("invalid JSON", "{\"fileType\": \"Plan\",", ["p.plan","invalid JSON"])
plancase("rally point in a no-fly cell", plan(good_items(), rally=[bl+[30.0]]), ["rally","blocked"])
plancase("rally point off the map", plan(good_items(), rally=[[32.0,-117.0,30.0]]), ["rally","outside"])
plancase("fence vertex at 0,0", plan(good_items(), fence=[{"inclusion":True,"version":1,"polygon":[[0,0],[0,0.001],[0.001,0]]}]), ["fence"], extra=["--fence"])
plancase("no map and no --allow-unchecked", plan(good_items()), ["no map","--allow-unchecked"], withmap=False)
plancase("threshold 0 on the plan path", plan(good_items()), ["--threshold"], extra=["--threshold","0"])
plancase("set-current past the end", plan(good_items()), ["--set-current 40","not an item"], extra=["--set-current","40"])
plancase("WPL: bad header", "QGC WPL 999\n", ["p.waypoints","QGC WPL 110"], ext="waypoints")
plancase("WPL: too few columns", "QGC WPL 110\n0\t1\t0\t16\t0\t0\n", ["p.waypoints","line"], ext="waypoints")
plancase("WPL: not a number", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t-117.1\t20\t1\n", ["p.waypoints","line"], ext="waypoints")
plancase("unknown extension", "x", ["p.kml",".plan"], ext="kml")
# ---- what the vehicle flies: from where it is, each item's footprint, the fence (issue 20) ----
case("upload: --from not the vehicle's cell", U("--map",D,"--from","0,13","--to","11,7"), 2, ["--from 0,13 is not the vehicle's cell","m from its centre","--start-elsewhere"])
case("upload: --start-elsewhere without --from", U("--map",D,"--to","11,7","--start-elsewhere"), 2, ["--start-elsewhere needs --from"])
case("upload: max-alt 1e30", U(*R,"--max-alt","1e30","--alt","1e30"), 2, ["--max-alt","10000"])
plancase("take-off away from the vehicle", plan([item(22,*c(0,13),30.0),item(16,*c(0,7),30.0),item(21,*c(0,7),0.0)]), ["mission item 0 (NAV_TAKEOFF) is","from where the vehicle is"])
plancase("loiter turns on PX4", plan(good_items(item(18,*c(0,13),30.0,params=(1,0,50,0)))), ["PX4 refuses NAV_LOITER_TURNS"])
plancase("acceptance radius 100 m beside buildings", plan(good_items(item(16,*c(0,13),30.0,params=(0,100,0,0)))), ["blocked"])
plancase("frame 0 at 100000 m", plan(good_items(item(16,*c(0,13),100000.0,frame=0))), ["mission item 2","above home"])
plancase("frame 10 (terrain)", plan(good_items(item(16,*c(0,13),5000.0,frame=10))), ["mission item 2","above terrain"])
plancase("jump forever", plan(good_items(item(177,0,0,0,frame=2,params=(1,-1,0,0)))), ["DO_JUMP","repeat count -1"])
plancase("rally point at -50 m", plan(good_items(), rally=[c(0,13)+[-50.0]]), ["rally point 0","-50"])
plancase("inclusion polygon at 10N 10E", plan(good_items(), fence=[{"inclusion":True,"version":1,"polygon":[[10,10],[10,10.01],[10.01,10]]}]), ["fence item 0","more than a cell off the map"], extra=["--fence"])
plancase("exclusion over the whole mission", plan(good_items(), fence=[{"inclusion":False,"version":1,"polygon":[c(-1,-1),c(17,-1),c(17,17),c(-1,17)]}]), ["fence item 0","exclusion zone"], extra=["--fence"])
plancase("exclusion circle of 1e30 m", plan(good_items(), fence=[], circles=[{"circle":{"center":c(14,2),"radius":1e30},"inclusion":False,"version":1}]), ["fence item 0","radius"], extra=["--fence"])
plancase("a fence left off silently", plan(good_items(), fence=[{"inclusion":True,"version":1,"polygon":[c(-1,-1),c(17,-1),c(17,17),c(-1,17)]}]), ["fence of 4 items","--skip-plan-fence"])
plancase("a key given twice (fileType)", plan(good_items()).replace('"fileType": "Plan"','"fileType": "Plan", "fileType": "Plan"'), ["p.plan","fileType","twice"])
plancase("valid plan along the route (must upload)", plan(good_items()), [], exit=0)
# ---- configs ----
def cfgcase(name, text, words, extra_files=None):
    files={"riskplan.toml":text}; files.update(extra_files or {})
    case("config: "+name, ["daemon","--config","{tmp}/riskplan.toml","--check"], 2, words, files=files)
L='[link]\naddress = "udpout:127.0.0.1:9"\n'
PL='[planner]\nmap = "{demo}"\n'
G='[goals]\ninbox = "inbox"\n[record]\ndir = "logs"\n'
cfgcase("not TOML", "[link\naddress=", ["riskplan.toml"])
cfgcase("unknown key", L+'colour = "red"\n'+PL+G, ["riskplan.toml","colour"])
cfgcase("threshold 0", L+PL+"threshold = 0.0\n"+G, ["planner.threshold"])
cfgcase("focal_w 0.5", L+PL+"focal_w = 0.5\n"+G, ["planner.focal_w"])
cfgcase("unknown search", L+PL+'search = "bfs"\n'+G, ["planner.search","bfs"])
cfgcase("unknown heuristic", L+PL+'heuristic = "magic"\n'+G, ["planner.heuristic","magic"])
cfgcase("altitude 500", L+PL+"altitude_m = 500.0\n"+G, ["planner.altitude_m"])
cfgcase("speed negative", L+PL+"speed_mps = -1.0\n"+G, ["planner.speed_mps"])
cfgcase("end hover", L+PL+'end = "hover"\n'+G, ["planner.end","hover"])
cfgcase("zero silence timeout", L+"silence_timeout_ms = 0\n"+PL+G, ["link.silence_timeout_ms"])
cfgcase("zero poll", L+PL+'[goals]\ninbox = "inbox"\npoll_ms = 0\n[record]\ndir = "logs"\n', ["goals.poll_ms"])
cfgcase("inbox is a file", L+PL+'[goals]\ninbox = "afile"\n[record]\ndir = "logs"\n', ["goals.inbox","file"], {"afile":"x"})
cfgcase("map missing", L+'[planner]\nmap = "nowhere.json"\n'+G, ["planner.map","nowhere.json"])
cfgcase("model file missing", L+PL+'model = "no.onnx"\n'+G, ["planner.model","no.onnx"])
cfgcase("models dir missing", L+PL+'models = "no-models"\n'+G, ["planner.models"])
cfgcase("allow_peers on udpout", L+'allow_peers = ["127.0.0.1"]\n'+PL+G, ["link.allow_peers","udpin"])
cfgcase("allow_peers not an address", '[link]\naddress = "udpin:0.0.0.0:14550"\nallow_peers = ["gcs"]\n'+PL+G, ["link.allow_peers[0]","gcs"])
cfgcase("address without a port", '[link]\naddress = "serial"\n'+PL+G, ["link.address"])
cfgcase("npy map without origin", L+'[planner]\nmap = "{root}/tests/fixtures/small-f8.npy"\n'+G, ["georeference"])
cfgcase("signing key wrong size", L+'signing_key = "k"\n'+PL+G, ["signing key"], {"k":"short"})
cfgcase("invalid UTF-8", None, ["riskplan.toml"])
cfgcase("unknown link scheme", '[link]\naddress = "foo:bar"\n'+PL+G, ["link.address","schemes"])
cfgcase("system id 0", L+"system_id = 0\n"+PL+G, ["link.system_id","broadcast"])
case("config: /dev/zero", ["daemon","--config","/dev/zero","--check"], 2, ["/dev/zero","not a regular file"])
case("valid: config check", ["daemon","--config","{tmp}/riskplan.toml","--check"], 0, ["configuration ok"], files={"riskplan.toml":L+PL+G})
# ---- goals ----
def goalcase(name, goal, words, exit=2):
    case("goal: "+name, ["daemon","--config","{tmp}/riskplan.toml","--check","--goal","{tmp}/g.json"], exit, words, files={"riskplan.toml":L+PL+G,"g.json":goal})
goalcase("not JSON", "{id: 1}", ["g.json","goal file"])
goalcase("id with a slash", '{"id": "../etc", "goal": {"cell": [11, 7]}}', ["g.json","id"])
goalcase("id starting with a dot", '{"id": ".x", "goal": {"cell": [11, 7]}}', ["g.json","id"])
goalcase("goal off the map", '{"id": "a", "goal": {"cell": [40, 7]}}', ["g.json","goal","outside"])
goalcase("goal blocked", '{"id": "a", "goal": {"cell": [14, 2]}}', ["g.json","blocked"])
goalcase("lat without lon", '{"id": "a", "goal": {"lat": 32.71}}', ["g.json","goal"])
goalcase("latitude 200", '{"id": "a", "goal": {"lat": 200, "lon": 8}}', ["g.json","latitude"])
goalcase("position far from the map", '{"id": "a", "goal": {"lat": 10, "lon": 8}}', ["g.json","outside the map"])
goalcase("a key given twice", '{"id": "a", "goal": {"cell": [11, 7], "cell": [3, 3]}}', ["g.json","cell","twice"])
goalcase("unknown field", '{"id": "a", "goal": {"cell": [11, 7]}, "priority": 1}', ["g.json","priority"])
goalcase("valid: a goal with a start is planned", '{"id": "a", "start": {"cell": [2, 15]}, "goal": {"cell": [11, 7]}}', ["21 moves"], exit=0)
# ---- tlogs ----
case("tlog: not a tlog", ["replay","{tmp}/x.tlog"], 2, ["x.tlog","not a tlog"], files={"x.tlog":"this is a text file, not MAVLink at all........."})
case("tlog: empty", ["replay","{tmp}/x.tlog"], 2, ["x.tlog"], files={"x.tlog":""})
case("tlog: missing", ["replay","{tmp}/none.tlog"], 2, ["none.tlog"])
case("tlog: a FIFO-like device", ["replay","/dev/zero"], 2, ["not a regular file"])
case("tlog: map broken", ["replay","{tmp}/x.tlog","--map","{tmp}/m.json"], 2, ["m.json"], files={"x.tlog":"x","m.json":"{"})

import sys
out=[]
def tv(v):
    return json.dumps(v)
for cs in cases:
    out.append("[[case]]")
    out.append("name = "+tv(cs["name"]))
    out.append("args = "+tv(cs["args"]))
    out.append("exit = %d"%cs["exit"])
    out.append("words = "+tv(cs["words"]))
    for k,v in cs["files"].items():
        if v is None:
            out.append("hex.%s = %s"%(tv(k), tv((L+PL+G).encode().hex()+"ff")))
        else:
            out.append("files.%s = %s"%(tv(k), tv(v)))
    for k,v in cs["hex"].items():
        out.append("hex.%s = %s"%(tv(k), tv(v)))
    out.append("")
hdr='''# The bad-input corpus: every case runs `riskplan` with `args` and must exit
# with `exit`, its standard error containing every one of `words`. `files`
# (text) and `hex` (bytes) are written into a fresh directory, `{tmp}`;
# `{root}` is the repository, `{demo}` the demo map, `{link}` a PX4 mock
# autopilot holding a mission: after every case its stored lists must be
# unchanged, unless the case is a valid upload. Run by tests/corpus.rs.
'''
open(sys.argv[1],"w").write(hdr+"\n"+"\n".join(out))
print(len(cases),"cases")
