cd /work/v17
export PYTHONPATH=/work/v17 XDG_CACHE_HOME=/tmp/v17cache
nice -n 10 /work/main/.venv/bin/python benchmarks/certified_campaign.py --arms panda --trials 1000 --mujoco 60 --workers 2 --cache /work/main/.cache/certified_v17.jsonl
nice -n 10 /work/main/.venv/bin/python benchmarks/certified_campaign.py --arms two_link ur5 --trials 1000 --mujoco 60 --workers 2 --cache /work/main/.cache/certified_v17.jsonl
