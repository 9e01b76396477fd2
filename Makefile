# riskplan: the two contracts with new users are `make demo` and `make test`.
CARGO ?= cargo
BIN := target/release/riskplan
DEMO_MAP := maps/city/demo.json
OUT := out

VENV := .venv
PYTHON ?= python3

PREFIX ?= $(HOME)/.local

.PHONY: docs all build install uninstall setup test test-install test-sitl demo bench bench-peers bench-hard maps eval-maps eval-val eval-table eval-general clean train-setup train-riskmap2 train-riskmap2-more train-city train-city-general train-state train-lambda

TRAIN_VENV := .venv-train
SIZE ?= 16

all: build

build:
	$(CARGO) build --release

## Installs riskplan for use outside the checkout: the binary in $(PREFIX)/bin, the trained
## models in $(PREFIX)/share/riskplan/models and the ONNX Runtime library (from the PyPI wheel
## that `make setup` fetches) in $(PREFIX)/share/riskplan/lib, where the binary looks for them.
SHARE := $(PREFIX)/share/riskplan
install: build setup
	install -d $(PREFIX)/bin $(SHARE)/models $(SHARE)/lib $(SHARE)/maps
	install -m 755 $(BIN) $(PREFIX)/bin/riskplan
	install -m 644 models/*.onnx models/*.md $(SHARE)/models/
	install -m 644 $(VENV)/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime*.so* $(SHARE)/lib/
	cp -R maps/city $(SHARE)/maps/
	@echo "installed $(PREFIX)/bin/riskplan (models and ONNX Runtime in $(SHARE)); make sure $(PREFIX)/bin is on PATH"

uninstall:
	rm -f $(PREFIX)/bin/riskplan
	rm -rf $(SHARE)

## The Python side of the tests: pymavlink mock autopilots and MAVSDK (idempotent).
setup: $(VENV)/.installed

$(VENV)/.installed: sitl/requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -r sitl/requirements.txt
	touch $@

## Formatting, lints and the whole test suite (installs what the tests need). The tests build
## the binary with the `test-hooks` feature (a planning delay to kill -9 into); shipped builds lack it.
test: setup
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --release --features riskplan/test-hooks -- -D warnings
	$(CARGO) test --workspace --release --features riskplan/test-hooks
	$(MAKE) --no-print-directory test-install

## The install step, from a clean prefix: the installed binary, run from another directory with
## no model or runtime variables set, plans with `focal` and checks a daemon configuration.
test-install:
	@tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	$(MAKE) --no-print-directory install PREFIX="$$tmp/prefix" > "$$tmp/install.log" 2>&1 || { cat "$$tmp/install.log"; exit 1; }; \
	cp maps/city/demo.json "$$tmp/" && cd "$$tmp" && \
	printf '[link]\naddress = "udpout:127.0.0.1:14550"\n[planner]\nmap = "demo.json"\nheuristic = "focal"\n[goals]\ninbox = "inbox"\n[record]\ndir = "logs"\n' > daemon.toml && \
	env -u RISKPLAN_MODELS -u RISKPLAN_ORT_LIB -u ORT_DYLIB_PATH "$$tmp/prefix/bin/riskplan" plan --map demo.json --from 2,15 --to 11,7 --heuristic focal | grep -q 'length guarantee: optimal' && \
	env -u RISKPLAN_MODELS -u RISKPLAN_ORT_LIB -u ORT_DYLIB_PATH "$$tmp/prefix/bin/riskplan" daemon --config daemon.toml --check | grep -q 'focal heuristic' && \
	echo "test-install: the installed riskplan plans with focal and checks a daemon config from $$tmp"

## End to end against the real autopilots: ArduPilot's ArduCopter SITL and PX4's SIH SITL,
## built from their own source (../shared/sitl/, see the READMEs there). Each test starts its own
## instance and stops it by its process id; they run two at a time (SITL_THREADS).
ARDUPILOT_SITL ?= ../shared/sitl/ardupilot/arducopter
PX4_SITL ?= ../shared/sitl/px4/px4-sitl
SITL_THREADS ?= 2
test-sitl: setup
	@missing=""; \
	[ -x "$(ARDUPILOT_SITL)" ] || missing="$$missing\n  - ArduCopter SITL: no executable at $(ARDUPILOT_SITL) (set ARDUPILOT_SITL=...; build it with ./waf configure --board sitl && ./waf copter, see ../shared/sitl/ardupilot/README.md)"; \
	[ -x "$(PX4_SITL)" ] || missing="$$missing\n  - PX4 SITL: no executable at $(PX4_SITL) (set PX4_SITL=...; see ../shared/sitl/px4/README.md)"; \
	if [ -n "$$missing" ]; then printf "make test-sitl needs the real autopilots:$$missing\n" >&2; exit 1; fi
	ARDUPILOT_SITL=$(abspath $(ARDUPILOT_SITL)) PX4_SITL=$(abspath $(PX4_SITL)) \
	  $(CARGO) test --release --features test-hooks --test tests real_sitl -- --ignored --test-threads $(SITL_THREADS)

## The whole story on the bundled defaults: plan and draw a route, then run
## the daemon against the mock PX4 autopilot, drop a goal, show the verified
## upload and a picture of the recorded mission, stop everything.
demo: build setup
	@mkdir -p $(OUT)
	$(BIN) plan --map $(DEMO_MAP) --from 2,15 --to 11,7 --png $(OUT)/demo-route.png
	$(BIN) plan --map $(DEMO_MAP) --from 2,15 --to 11,7 --json > $(OUT)/demo-route.json
	@echo "route JSON: $(OUT)/demo-route.json; picture: $(OUT)/demo-route.png"
	BIN=$(BIN) OUT=$(OUT) MAP=$(DEMO_MAP) sitl/demo.sh

## The README's picture, as `plan --png` draws it now (a test compares the two).
docs: build
	$(BIN) plan --map $(DEMO_MAP) --from 2,15 --to 11,7 --png docs/demo-route.png

## Criterion benches and the per-task timing table; transformer inference through ONNX Runtime.
bench: setup
	$(CARGO) bench --bench exact
	$(CARGO) bench --bench search
	$(CARGO) bench --bench inference

## riskplan beside WC-A* and WC-EBBA* in one interleaved run. Build the peers first, as
## ../shared/bench/peers/README.md says, and name the binary: ROADHOG=.../bin/roadhog. The hard
## family (seeded low-risk maps, long binding tasks), the small binding tasks and the shared set;
## the table in out/bench-peers/table.md, per-task JSON beside it. About an hour on 2 cores, most
## of it sampling the hard tasks (a 4096 family, --size 4096 --min-manhattan 1500, found no task
## in 25 minutes of sampling and is left out).
ROADHOG ?= ../peers/wc/biobj/src/bin/roadhog
TO_ROADHOG ?= ../shared/bench/peers/to_roadhog.py
EXACT_SET ?= ../shared/bench/exact
SBS = $(VENV)/bin/python benches/side_by_side.py --riskplan $(BIN) --roadhog $(ROADHOG) --to-roadhog $(TO_ROADHOG) \
  --python $(VENV)/bin/python --out $(OUT)/bench-peers
bench-peers: build setup
	@[ -x "$(ROADHOG)" ] || { echo "bench-peers needs the peers: build them as ../shared/bench/peers/README.md says and set ROADHOG=" >&2; exit 1; }
	@mkdir -p $(OUT)/bench-peers
	@printf '| family | tasks | riskplan median / mean / worst ms | WC-A* | WC-EBBA* | per task riskplan / WC-A*, / WC-EBBA*, / better peer (medians) | mean / worst against the better peer | length mismatches |\n|---|---|---|---|---|---|---|---|\n' > $(OUT)/bench-peers/table.md
	$(SBS) --family hard1024-u001 --size 1024 --maps 5 --tasks 4 --min-manhattan 500 --low-max 0.001 --seed 24001 --binding | tee -a $(OUT)/bench-peers/table.md
	$(SBS) --family hard1024-u0005 --size 1024 --maps 5 --tasks 2 --min-manhattan 900 --low-max 0.0005 --seed 24002 --binding | tee -a $(OUT)/bench-peers/table.md
	$(SBS) --family hard2048-u001 --size 2048 --maps 5 --tasks 2 --min-manhattan 800 --low-max 0.001 --seed 24003 --binding | tee -a $(OUT)/bench-peers/table.md
	$(SBS) --family binding16 --size 16 --maps 30 --tasks 3 --low-max 0.01 --seed 24016 --binding --reps 20 | tee -a $(OUT)/bench-peers/table.md
	for s in 32 64; do $(SBS) --family binding$$s --tasks-from "$(EXACT_SET)/thirds$$s-m*.tasks.jsonl" --binding --reps 20 | tee -a $(OUT)/bench-peers/table.md; done
	for s in 16 32 64 128 256 1024; do $(SBS) --family shared$$s --tasks-from "$(EXACT_SET)/thirds$$s-m*.tasks.jsonl" --reps 5 | tee -a $(OUT)/bench-peers/table.md; done
	@cat $(OUT)/bench-peers/table.md

## The hard tasks (bench-peers' hard 1024 families, binding only): exact beside lagrange and the
## learned mode (lagrange-learned), interleaved, 3 rounds; the table in out/bench-hard/table.md.
## About 15 minutes on 2 cores, most of it sampling the tasks (kept in out/bench-hard).
bench-hard: build setup
	@mkdir -p $(OUT)/bench-hard
	$(VENV)/bin/python benches/hard_table.py --riskplan $(BIN) --out $(OUT)/bench-hard | tee $(OUT)/bench-hard/table.md

## Regenerate the bundled map sets (the same bytes for the same seeds).
maps: build
	for s in 16 24 32 64; do rm -rf maps/random$$s; $(BIN) gen-maps --kind random --size $$s --count 30 --seed $$s --out maps/random$$s > /dev/null; done
	rm -rf maps/city16; $(BIN) gen-maps --kind city --size 16 --count 30 --seed 1016 --out maps/city16 > /dev/null
	$(BIN) gen-maps --kind city --size 16 --count 1 --seed 2026 --wind-dir 250 --name demo --geofence maps/city/demo-fence.geojson --out maps/city

## Maps for the learned models' evaluation, split by seed and generated (not bundled): the
## validation maps (seeds 7016, 7024, 7032, 7116), where every choice of decoding, weight,
## checkpoint or threshold is made (make eval-val), and the test maps (seeds 8016, 8024, 8032,
## 8116), used once per model for the README's Table I (make eval-table). EVAL_MAPS maps per set,
## the paper's recipe (a third safe, a third U(1e-6, 0.01), a third blocked; the city generator
## for city16); a set already there is kept. Training data uses seeds 1-6 (make train-*).
EVAL_MAPS ?= 1000
EVAL_TASKS ?= 10000
EVAL_SETS := random16 random24 random32 city16
comma := ,
eval_seed = $(if $(filter city16,$(2)),$(1)116,$(1)0$(patsubst random%,%,$(2)))
eval_kind = $(if $(filter city16,$(1)),city,random)
eval_size = $(if $(filter city16,$(1)),16,$(patsubst random%,%,$(1)))
eval-maps: build
	@set -e; $(foreach split,val test,$(foreach set,$(EVAL_SETS), \
	  if [ ! -d $(OUT)/eval/$(split)/$(set) ]; then mkdir -p $(OUT)/eval/$(split); rm -rf $(OUT)/eval/$(split)/$(set).part; \
	  $(BIN) gen-maps --kind $(call eval_kind,$(set)) --size $(call eval_size,$(set)) --count $(EVAL_MAPS) \
	    --seed $(call eval_seed,$(if $(filter val,$(split)),7,8),$(set)) --out $(OUT)/eval/$(split)/$(set).part > /dev/null; \
	  mv $(OUT)/eval/$(split)/$(set).part $(OUT)/eval/$(split)/$(set); fi;))
	@echo "evaluation maps: $(OUT)/eval/val (seeds 7016, 7024, 7032, 7116), $(OUT)/eval/test (seeds 8016, 8024, 8032, 8116)"

## The choices, on the validation maps only: riskmap2's off-route weight (--off-route-weight, each
## of SWEEP_W) against Manhattan, asd-paper, EVAL_TASKS tasks per set; the table in
## out/eval/val/sweep.md; and the validation column of Table I (EVAL_H, asd-paper). SWEEP_W= skips
## the sweep.
SWEEP_W ?= 1 1.5 2 3 4
EVAL_H ?= manhattan,exact,riskmap2,riskmap2-argmax,focal,lagrange,riskmap2-oracle
## Riskmap-state (10-20 ms a query) runs on the sets the paper reports it for, into <set>-<search>+state.json.
STATE_SETS ?= random16
## One evaluation run: $(call eval_run,SPLIT,SET,HEURISTICS,FLAGS,STEM) writes out/eval/SPLIT/STEM.json and .txt.
eval_run = $(BIN) eval --maps "$(OUT)/eval/$(1)/$(2)/*.json" --tasks $(EVAL_TASKS) --seed 1 --heuristic $(3) $(4) \
  --json-out $(OUT)/eval/$(1)/$(5).json > $(OUT)/eval/$(1)/$(5).txt
eval-val: eval-maps setup
	@$(foreach set,$(STATE_SETS),$(call eval_run,val,$(set),state,--search asd-paper,$(set)-asd-paper+state) &&) true
	@$(foreach set,$(EVAL_SETS),$(call eval_run,val,$(set),$(EVAL_H),--search asd-paper,$(set)-asd-paper) && \
	  $(foreach w,$(SWEEP_W),$(call eval_run,val,$(set),riskmap2,--search asd-paper --off-route-weight $(w),$(set)-w$(w)) &&)) true
	$(if $(SWEEP_W),$(VENV)/bin/python models/eval_table.py $(OUT)/eval/val --sweep $(SWEEP_W) | tee $(OUT)/eval/val/sweep.md)

## The paper's Table I on the test maps (make eval-maps; run once per model, after every choice
## was made on the validation maps): every heuristic of EVAL_H, both searches, EVAL_TASKS tasks per
## set; tables in out/eval/test/*.txt, JSON next to them; the paper's table beside ours, with the
## validation figures (make eval-val) beside the test ones, in out/eval/table1.md and as bars in
## out/eval/table1.png (riskmap2-oracle: Riskmap2.0 with perfect labels, what training can reach).
eval-table: eval-maps setup
	@$(foreach set,$(STATE_SETS),$(foreach search,asd-paper asd, \
	  $(call eval_run,test,$(set),state,--search $(search),$(set)-$(search)+state) &&)) true
	@$(foreach set,$(EVAL_SETS),$(foreach search,asd-paper asd, \
	  $(call eval_run,test,$(set),$(EVAL_H),--search $(search),$(set)-$(search)) &&) \
	  $(call eval_run,test,$(set),exact$(comma)focal$(comma)lagrange,--no-shortcut,$(set)-asd-noshortcut) &&) true
	$(VENV)/bin/pip install --quiet --disable-pip-version-check matplotlib
	$(VENV)/bin/python models/eval_table.py $(OUT)/eval/test --val $(OUT)/eval/val --png $(OUT)/eval/table1.png | tee $(OUT)/eval/table1.md

## Generalisation of the city model: 100 unseen city maps per set, each set changing one thing
## against its training maps (wind speed, a fixed direction, building layout, the wake model, the
## .npy format), Manhattan against Riskmap2.0 with each of GEN_MODELS (--model), asd-paper, 1000
## tasks; the table in out/general/general.md.
GEN_MODELS ?= models/riskmap2-city16.onnx models/riskmap2-16.onnx
GEN_SETS := base wind4 wind14 dir37 dense big gaussian npy
gen_args_base := --seed 9301
gen_args_wind4 := --seed 9302 --wind-speed 4
gen_args_wind14 := --seed 9303 --wind-speed 14
gen_args_dir37 := --seed 9304 --wind-dir 37
gen_args_dense := --seed 9305 --buildings 14,20 --side 10,30
gen_args_big := --seed 9306 --buildings 2,4 --side 40,70 --height 30,80
gen_args_gaussian := --seed 9307 --wake gaussian
gen_args_npy := --seed 9301 --format npy
gen_desc_base := nothing (same generator, unseen seeds)
gen_desc_wind4 := wind 4 m/s (trained at 8)
gen_desc_wind14 := wind 14 m/s
gen_desc_dir37 := wind from 37 degrees on every map (trained on multiples of 5, drawn per map)
gen_desc_dense := 14-20 buildings of 10-30 m (trained 5-10 of 12-40 m)
gen_desc_big := 2-4 buildings of 40-70 m, 30-80 m tall
gen_desc_gaussian := another wake model (Gaussian, Bastankhah and Porte-Agel)
gen_desc_npy := the base maps as .npy (no generator kind: the model must be named)
gen_maps = $(if $(filter npy,$(1)),$(OUT)/general/$(1)/*.npy,$(OUT)/general/$(1)/*.json)
eval-general: build setup
	@rm -rf $(OUT)/general; mkdir -p $(OUT)/general
	@$(foreach set,$(GEN_SETS),$(BIN) gen-maps --kind city --size 16 --count 100 --out $(OUT)/general/$(set) $(gen_args_$(set)) > /dev/null && \
	  printf '%s\t%s\n' $(set) '$(gen_desc_$(set))' >> $(OUT)/general/sets.tsv &&) true
	@$(foreach set,$(GEN_SETS),$(foreach m,$(GEN_MODELS), \
	  $(BIN) eval --maps "$(call gen_maps,$(set))" --tasks 1000 --seed 1 --heuristic manhattan,riskmap2 --search asd-paper --model $(m) \
	    --json-out $(OUT)/general/$(set)--$(basename $(notdir $(m))).json > $(OUT)/general/$(set)--$(basename $(notdir $(m))).txt &&)) true
	$(PYTHON) models/eval_general.py $(OUT)/general | tee $(OUT)/general/general.md

## The training side (PyTorch, about 5.6 GB): never needed by `make test`.
train-setup: $(TRAIN_VENV)/.installed

$(TRAIN_VENV)/.installed: models/train/requirements.txt
	$(PYTHON) -m venv $(TRAIN_VENV)
	$(TRAIN_VENV)/bin/pip install --quiet --disable-pip-version-check -r models/train/requirements.txt
	touch $@

## Riskmap2.0 for one map size: datasets (train R2MAPS maps x 130 tasks, val 100 x 20), training
## with resumable checkpoints in out/train, ONNX export, golden file and loss curve in models/.
## KIND=city trains on the city generator's maps (models/riskmap2-city16).
KIND ?= random
## The first rounds of riskmap2-16 and riskmap2-city16 were made with these (2000 maps, 10 epochs,
## 2 x 2-cell tokens; the committed ones are fine-tuned from them: train-riskmap2-more,
## train-city-general); riskmap2-24 with R2ARGS='--epochs 5 --patch 2', riskmap2-32 with 1000 maps
## and 2 epochs (their cards say so).
R2MAPS ?= 2000
R2ARGS ?= --epochs 10 --patch 2
R2NAME = riskmap2-$(if $(filter city,$(KIND)),city,)$(SIZE)
train-riskmap2: build train-setup
	@mkdir -p $(OUT)/data
	$(BIN) dataset riskmap2 --kind $(KIND) --size $(SIZE) --maps $(R2MAPS) --tasks-per-map 130 --seed 1 --split train --out $(OUT)/data/$(R2NAME)-train.npz
	$(BIN) dataset riskmap2 --kind $(KIND) --size $(SIZE) --maps 100 --tasks-per-map 20 --seed 1 --split val --out $(OUT)/data/$(R2NAME)-val.npz
	$(TRAIN_VENV)/bin/python models/train/train_riskmap2.py --train $(OUT)/data/$(R2NAME)-train.npz \
	  --val $(OUT)/data/$(R2NAME)-val.npz --out models/$(R2NAME) --work $(OUT)/train $(R2ARGS) $(TRAIN_ARGS)
	$(TRAIN_VENV)/bin/python models/train/card.py models/$(R2NAME) --notes models/notes/$(R2NAME).md

## Riskmap-state for 16 x 16 and 64 x 64 together: datasets (train STATE_MAPS maps x 64 labels per
## size, val and test 100 x 20 each, every label with its Lagrangian bound), training with
## resumable checkpoints (the model learns a correction to the bound), the test split measured
## once after training, ONNX export (full and cached pair), golden file and card.
STATE_MAPS ?= 16000
STATE_ARGS ?= --epochs 2 --threads 2
train-state: build train-setup
	@mkdir -p $(OUT)/data
	$(BIN) dataset state --sizes 16,64 --maps $(STATE_MAPS) --labels-per-map 64 --seed 1 --split train --out $(OUT)/data/state2-$(STATE_MAPS)-train.npz
	for split in val test; do \
	  $(BIN) dataset state --sizes 16,64 --maps 100 --labels-per-map 20 --seed 1 --split $$split --out $(OUT)/data/state2-$$split.npz; \
	done
	$(TRAIN_VENV)/bin/python models/train/train_state.py --train $(OUT)/data/state2-$(STATE_MAPS)-train.npz \
	  --val $(OUT)/data/state2-val.npz --test $(OUT)/data/state2-test.npz --out models/riskmap-state \
	  --work $(OUT)/train-state2-$(STATE_MAPS) $(STATE_ARGS) \
	  --data "riskplan dataset state --sizes 16,64 --maps $(STATE_MAPS) --labels-per-map 64 --seed 1 --split train" \
	  --make "make train-state" $(TRAIN_ARGS)
	$(TRAIN_VENV)/bin/python models/train/card.py models/riskmap-state --notes models/notes/riskmap-state.md

## The Lagrangian multiplier model (lagrange-learned): training maps, labels per multiplier from
## riskplan eval --per-task, a softmax over multipliers fitted with numpy, ONNX export (a few seconds
## after about 3 minutes of data), cached in out/lambda.
train-lambda: build train-setup
	$(TRAIN_VENV)/bin/python models/train/train_lambda.py --bin $(BIN) --work $(OUT)/lambda --out models/lagrange-lambda

## The committed riskmap2-16: the 10-epoch model of train-riskmap2 SIZE=16 fine-tuned 5 epochs on
## 4000 fresh maps (seed 4, work dir train-more), then 5 more on another 4000 (MORE_ROUND=2: seed 5,
## from the first round's checkpoint, work dir train-more2), and so on (MORE_ROUND=3: seed 6). Needs
## $(OUT)/train/riskmap2-16.pt and the validation set from it.
MORE_ROUND ?= 2
more_seed_1 := 4
more_seed_2 := 5
more_init_1 := $(OUT)/train/riskmap2-16.pt
more_seed_3 := 6
more_init_2 := $(OUT)/train-more/riskmap2-16.pt
more_init_3 := $(OUT)/train-more2/riskmap2-16.pt
more_work_1 := $(OUT)/train-more
more_work_2 := $(OUT)/train-more2
more_work_3 := $(OUT)/train-more3
train-riskmap2-more: build train-setup
	@mkdir -p $(OUT)/data
	$(BIN) dataset riskmap2 --kind random --size 16 --maps 4000 --tasks-per-map 130 --seed $(more_seed_$(MORE_ROUND)) --split train --out $(OUT)/data/riskmap2-16-more$(MORE_ROUND)-train.npz
	$(TRAIN_VENV)/bin/python models/train/train_riskmap2.py --train $(OUT)/data/riskmap2-16-more$(MORE_ROUND)-train.npz \
	  --val $(OUT)/data/riskmap2-16-val.npz --out models/riskmap2-16 --work $(more_work_$(MORE_ROUND)) \
	  --epochs 5 --patch 2 --lr 5e-4 --init $(more_init_$(MORE_ROUND)) \
	  --data "riskplan dataset riskmap2 --kind random --size 16 --maps 4000 --seed $(more_seed_$(MORE_ROUND))" \
	  --make "make train-riskmap2-more MORE_ROUND=$(MORE_ROUND)" $(TRAIN_ARGS)
	$(TRAIN_VENV)/bin/python models/train/card.py models/riskmap2-16 --notes models/notes/riskmap2-16.md

## Riskmap2.0 for 16 x 16 city maps (the first city model; its checkpoint seeds the next).
train-city:
	$(MAKE) train-riskmap2 KIND=city SIZE=16 TRAIN_ARGS="$(TRAIN_ARGS)"

## The committed riskmap2-city16: the first city model fine-tuned 6 epochs on city maps whose wind
## speed, building count and sizes are drawn per map (dataset --vary, seed 3), for maps it was not
## trained on (make eval-general measures that). Needs $(OUT)/train/riskmap2-city16.pt from train-city.
train-city-general: build train-setup
	@mkdir -p $(OUT)/data
	$(BIN) dataset riskmap2 --kind city --vary --size 16 --maps 2000 --tasks-per-map 130 --seed 3 --split train --out $(OUT)/data/cityv16-train.npz
	$(BIN) dataset riskmap2 --kind city --vary --size 16 --maps 100 --tasks-per-map 20 --seed 3 --split val --out $(OUT)/data/cityv16-val.npz
	$(TRAIN_VENV)/bin/python models/train/train_riskmap2.py --train $(OUT)/data/cityv16-train.npz \
	  --val $(OUT)/data/cityv16-val.npz --out models/riskmap2-city16 --work $(OUT)/train-general \
	  --epochs 6 --patch 2 --lr 5e-4 --init $(OUT)/train/riskmap2-city16.pt \
	  --data "riskplan dataset riskmap2 --kind city --vary --size 16 --seed 3" --make "make train-city-general" $(TRAIN_ARGS)
	$(TRAIN_VENV)/bin/python models/train/card.py models/riskmap2-city16 --notes models/notes/riskmap2-city16.md

clean:
	$(CARGO) clean
	rm -rf $(OUT) $(VENV)
