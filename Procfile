web: gunicorn --bind ${BLUELIGHT_HOST:-127.0.0.1}:${PORT:-8050} --no-control-socket --workers 1 --threads 8 --timeout 120 --keep-alive 75 'dashboard.app:server_from_env()'
worker: bluelight worker --url ${REDIS_URL:-redis://127.0.0.1:6379/0}
