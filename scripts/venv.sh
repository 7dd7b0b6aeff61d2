# Sourced by the set-up scripts: `ensure_venv DIR PACKAGES…` creates a local virtualenv with
# exactly these pinned packages unless DIR/.stamp says it already has them.
ensure_venv() {
  local venv="$1"
  shift
  local want="$*"
  if [ -f "$venv/.stamp" ] && [ "$(cat "$venv/.stamp")" = "$want" ]; then
    return 0
  fi
  echo "setup: creating $venv with $want" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@"
  "$venv/bin/python" -m pip freeze > "$venv/freeze.txt"
  echo "$want" > "$venv/.stamp"
}
