# Everything a fresh clone needs: `make test` and `make demo` build the virtualenv themselves.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: test demo lint bench install clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check twin tests benchmarks
	$(BIN)/python -m pytest -q -n auto --dist loadgroup

# The thesis experiments: free motion (no smoothing, sigmoid), force feedback, contact;
# each run's MCAP log, HTML report and MP4 replay under renders/ (generated, not committed).
# Two runs at a time (run -> report -> render each), one per core.
RUNS := free-motion:none free-motion:sigmoid force-feedback:- contact:-

demo: $(STAMP)
	mkdir -p renders/design
	$(BIN)/twin check --json renders/check.json
	@set -e; i=0; pids=""; for r in $(RUNS); do \
	  name=$${r%%:*}; smooth=$${r##*:}; \
	  if [ "$$smooth" = "-" ]; then dir=renders/$$name; set=""; \
	  else dir=renders/$$name-$$smooth; set="--set smoothing=$$smooth"; fi; \
	  mkdir -p $$dir; \
	  ( $(BIN)/twin run $$name $$set --out $$dir --quiet && \
	    $(BIN)/twin report $$dir/$$name.mcap --out $$dir/report && \
	    $(BIN)/twin render $$dir/$$name.mcap --out $$dir/$$name.mp4 --no-shadows --quiet \
	  ) > $$dir/demo.log 2>&1 & pids="$$pids $$!:$$dir"; i=$$((i + 1)); \
	  if [ $$((i % 2)) -eq 0 ]; then \
	    for p in $$pids; do wait $${p%%:*} || { cat $${p#*:}/demo.log; exit 1; }; \
	      cat $${p#*:}/demo.log; done; pids=""; fi; \
	done; for p in $$pids; do wait $${p%%:*} || { cat $${p#*:}/demo.log; exit 1; }; \
	  cat $${p#*:}/demo.log; done
	$(BIN)/twin report renders/free-motion-none/free-motion.mcap \
	  renders/free-motion-sigmoid/free-motion.mcap --out renders/free-motion-overlay/report
	$(BIN)/twin design datasheet --json renders/design/datasheet.json --out renders/design
	@echo; echo "Outputs under renders/: check.json; per run DIR/NAME.mcap (open in Foxglove"
	@echo "with docs/foxglove/twin-layout.json), DIR/report/report.html and metrics.json,"
	@echo "DIR/NAME.mp4 and DIR/NAME.thumb.png; free-motion-overlay/report/ (both smoothing"
	@echo "modes in one figure set); design/datasheet.*"
	@$(BIN)/python -m twin.report.summary renders

bench: $(STAMP)
	$(BIN)/python benchmarks/kinematics.py
	$(BIN)/python benchmarks/env.py

lint: $(STAMP)
	$(BIN)/ruff check twin tests benchmarks

clean:
	rm -rf $(VENV) renders .pytest_cache .hypothesis

# The pictures in models/*.md (models/images/, committed): each model file at its `home`
# keyframe, rendered offscreen by twin.render.model.
.PHONY: model-pictures
model-pictures: $(STAMP)
	mkdir -p models/images
	MUJOCO_GL=egl $(BIN)/python -m twin.render.model models/haptic6dof.xml --out models/images/haptic6dof.png --azimuth 60 --elevation -25
	MUJOCO_GL=egl $(BIN)/python -m twin.render.model models/crs_a465.xml --out models/images/crs_a465.png --azimuth 120 --elevation -20
	MUJOCO_GL=egl $(BIN)/python -m twin.render.model models/scene.xml --out models/images/scene.png --azimuth 110 --elevation -30
