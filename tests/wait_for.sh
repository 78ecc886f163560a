# Sourced by the shell checks: wait_for SECONDS COMMAND... polls COMMAND
# every 50 ms until it succeeds (0) or SECONDS pass (1). The checks wait on
# what they need to see, never on a fixed sleep.
wait_for() {
  _limit=$(( $1 * 20 )); shift
  _i=0
  while ! "$@" > /dev/null 2>&1; do
    _i=$((_i + 1))
    [ $_i -ge $_limit ] && return 1
    sleep 0.05
  done
  return 0
}
