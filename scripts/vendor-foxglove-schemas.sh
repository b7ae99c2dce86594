#!/usr/bin/env bash
# Re-create the vendored Foxglove JSON schemas in services/pegsim/schemas/foxglove/ from the npm
# package @foxglove/schemas 2.1.0 (see NOTICE.md there). With --check, write nothing and fail
# if any vendored file differs from the package's schema. Needs npm and node.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="$root/services/pegsim/schemas/foxglove"
schemas=(SceneUpdate FrameTransforms PosesInFrame Log)
check=false
[[ "${1:-}" == "--check" ]] && check=true

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent @foxglove/schemas@2.1.0 >/dev/null && tar xzf foxglove-schemas-2.1.0.tgz)

status=0
for name in "${schemas[@]}"; do
    NAME="$name" node -e '
        const all = require(process.argv[1]);
        process.stdout.write(JSON.stringify(all[process.env.NAME], null, 2) + "\n");
    ' "$work/package/dist/jsonschema/index.js" >"$work/$name.json"
    if $check; then
        if ! cmp -s "$work/$name.json" "$dest/$name.json"; then
            echo "$dest/$name.json differs from @foxglove/schemas 2.1.0" >&2
            status=1
        fi
    else
        cp "$work/$name.json" "$dest/$name.json"
    fi
done
$check && [[ $status == 0 ]] && echo "vendored schemas match @foxglove/schemas 2.1.0"
exit $status
