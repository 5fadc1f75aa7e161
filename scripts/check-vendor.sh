#!/usr/bin/env bash
# Checks that each vendored crate, vendor/<crate>, is exactly its crates.io release plus the patch
# series in vendor/<crate>-patches (index and reasons: vendor/<crate>/PATCHED.md). The crates:
# rustdds 0.15.1 and ros2-client 0.12.1.
#
#   scripts/check-vendor.sh [--crate C]               check C, or every vendored crate (read-only;
#                                                     what scripts/test-all.sh runs)
#   scripts/check-vendor.sh [--crate C] --export DIR  write the release + the series to DIR as a git
#                                                     repository, one commit per patch (its header
#                                                     is the commit message); C defaults to rustdds
#   scripts/check-vendor.sh [--crate C] --import DIR  rewrite the series from DIR's commits and
#                                                     vendor/<crate> from DIR's last commit, then check
#
# Changing a fork: --export to a new directory, edit there with git (amend a commit, `git rebase
# -i`, or add a commit whose message says what, why, which test guards it and whether it is worth
# offering upstream), --import, then update the table in vendor/<crate>/PATCHED.md.
#
# The pristine source is the .crate file in cargo's cache (checked against the SHA-256 that
# crates.io publishes); when it is not there, a throwaway project depending on <crate> =<version> is
# fetched with `cargo fetch` (offline first, then from crates.io). Temporary files are removed.
set -euo pipefail

CRATES=(rustdds ros2-client)
# Selects crate $1: its version, the checksum of its .crate in the crates.io index (as a Cargo.lock
# records it) and what is vendored of the published package (the rest: examples, tests, CI files).
select_crate() {
    case $1 in
        rustdds)
            CRATE=rustdds VERSION=0.15.1
            SHA256=42683a88b9dc025d7d45771b88d20846443b4901ec4b045ca78b8dd316ab616f
            KEEP=(Cargo.toml LICENSE.md README.md src)
            ;;
        ros2-client)
            CRATE=ros2-client VERSION=0.12.1
            SHA256=1fe08f96d441e37bffbfa487f3feebbdc5952ee6db2edc7861592913328f7031
            KEEP=(Cargo.toml README.md src)
            ;;
        *)
            echo "check-vendor: unknown crate '$1' (vendored: ${CRATES[*]})" >&2
            exit 2
            ;;
    esac
    VENDOR=$ROOT/vendor/$CRATE
    PATCHES=$ROOT/vendor/$CRATE-patches
    SERIES=$PATCHES/series
}
# Files of vendor/<crate> that are ours, not part of the patched source.
OWN=(PATCHED.md)

ROOT=$(cd "$(dirname "$0")/.." && pwd)

die() {
    echo "check-vendor: $*" >&2
    exit 1
}
usage() {
    sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit "${1:-2}"
}

mode=check
dir=
only=
if [ "${1:-}" = --crate ]; then
    [ $# -ge 2 ] || usage
    only=$2
    shift 2
fi
case "${1:-}" in
    "") [ $# -eq 0 ] || usage ;;
    --export | --import)
        [ $# -eq 2 ] || usage
        mode=${1#--}
        dir=$2
        ;;
    -h | --help) usage 0 ;;
    *)
        echo "check-vendor: unknown argument '$1'" >&2
        usage
        ;;
esac

tmp=$(mktemp -d "${TMPDIR:-/tmp}/check-vendor.XXXXXX")
trap 'rm -rf "$tmp"' EXIT

sha256() {
    if command -v sha256sum >/dev/null; then sha256sum "$1"; else shasum -a 256 "$1"; fi | cut -d' ' -f1
}

# The cached .crate whose checksum is the published one, under cargo home $1.
find_crate() {
    local f
    for f in "$1"/registry/cache/*/"$CRATE-$VERSION.crate"; do
        if [ -f "$f" ] && [ "$(sha256 "$f")" = "$SHA256" ]; then
            echo "$f"
            return 0
        fi
    done
    return 1
}

# Unpacks the published package into $tmp/pristine/$CRATE-$VERSION.
fetch_pristine() {
    local cargo_home=${CARGO_HOME:-$HOME/.cargo} crate proj=$tmp/fetch host
    if ! crate=$(find_crate "$cargo_home"); then
        mkdir -p "$proj/src"
        : >"$proj/src/lib.rs"
        cat >"$proj/Cargo.toml" <<EOF
[package]
name = "check-vendor-fetch"
version = "0.0.0"
edition = "2021"
publish = false

[dependencies]
$CRATE = "=$VERSION"

[workspace]
EOF
        host=$(rustc -vV | sed -n 's/^host: //p')
        if ! (cd "$proj" && cargo fetch --offline --target "$host") >"$tmp/fetch.log" 2>&1; then
            (cd "$proj" && cargo fetch --target "$host") >"$tmp/fetch.log" 2>&1 ||
                die "cargo fetch of $CRATE =$VERSION failed:
$(cat "$tmp/fetch.log")"
        fi
        if ! crate=$(find_crate "$cargo_home"); then
            # Cargo had the unpacked source but no longer the .crate (its cache cleaner removes
            # them separately): download it once more into a temporary cargo home.
            mkdir -p "$tmp/cargo-home"
            for f in config.toml config credentials.toml; do
                [ ! -f "$cargo_home/$f" ] || cp "$cargo_home/$f" "$tmp/cargo-home/"
            done
            (cd "$proj" && CARGO_HOME=$tmp/cargo-home cargo fetch --target "$host") >"$tmp/fetch.log" 2>&1 ||
                die "cargo fetch of $CRATE =$VERSION (temporary CARGO_HOME) failed:
$(cat "$tmp/fetch.log")"
            crate=$(find_crate "$tmp/cargo-home") ||
                die "no $CRATE-$VERSION.crate with SHA-256 $SHA256 after cargo fetch"
        fi
    fi
    mkdir -p "$tmp/pristine"
    tar -xzf "$crate" -C "$tmp/pristine"
    [ -d "$tmp/pristine/$CRATE-$VERSION/src" ] || die "$crate holds no $CRATE-$VERSION/src"
}

# Copies the vendored part of the published package to $1 (a new directory).
make_base() {
    local k
    mkdir -p "$1"
    for k in "${KEEP[@]}"; do
        [ -e "$tmp/pristine/$CRATE-$VERSION/$k" ] || die "the published package has no $k"
        cp -R "$tmp/pristine/$CRATE-$VERSION/$k" "$1/"
    done
}

# The patch names listed in series file $1, in order (blank lines and # comments skipped).
series_of() {
    sed -e 's/#.*//' -e 's/[[:space:]]*$//' -e '/^$/d' "$1"
}

# Checks that series file $1 and the *.patch files of its directory name each other.
check_series() {
    local d p
    d=$(dirname "$1")
    [ -f "$1" ] || die "no series file $1"
    while read -r p; do
        [ -f "$d/$p" ] || die "$1 names $p, which does not exist"
    done < <(series_of "$1")
    for p in "$d"/*.patch; do
        [ -e "$p" ] || continue
        series_of "$1" | grep -qxF "$(basename "$p")" || die "$p is not listed in $1"
    done
    if [ "$(series_of "$1" | sort | uniq -d)" ]; then
        die "$1 lists a patch twice"
    fi
}

# Applies series file $1 to directory $2 (outside any git repository).
apply_series() {
    local d p
    d=$(dirname "$1")
    while read -r p; do
        (cd "$2" && GIT_CEILING_DIRECTORIES=$(dirname "$2") git apply --whitespace=nowarn "$d/$p") \
            >"$tmp/apply.log" 2>&1 ||
            die "$p does not apply to $CRATE $VERSION + the patches before it:
$(cat "$tmp/apply.log")"
    done < <(series_of "$1")
}

# Regular files and symlinks under $1, relative, sorted; files named in OWN (at the top) left out
# when $2 is "own".
list_files() {
    (cd "$1" && find . \( -type f -o -type l \) | sed 's|^\./||' | LC_ALL=C sort) |
        if [ "${2:-}" = own ]; then grep -vxF -f <(printf '%s\n' "${OWN[@]}") || true; else cat; fi
}

# True when files $1 and $2 are both executable or both not.
same_x() { { [ -x "$1" ] && [ -x "$2" ]; } || { [ ! -x "$1" ] && [ ! -x "$2" ]; }; }

# Compares tree $1 (expected) with tree $2 (what is there, named $3 in messages; OWN files
# excluded when $4 is "own"). Names the first difference in path order and counts them all.
compare_trees() {
    local exp=$1 got=$2 name=$3 f first= why= n=0 d
    list_files "$exp" >"$tmp/exp.list"
    list_files "$got" "${4:-}" >"$tmp/got.list"
    while read -r f; do
        d=
        if ! grep -qxF -- "$f" "$tmp/got.list"; then
            d="missing ($VERSION + the series has it)"
        elif ! grep -qxF -- "$f" "$tmp/exp.list"; then
            d="extra (neither $VERSION nor a patch has it)"
        elif [ -L "$exp/$f" ] || [ -L "$got/$f" ]; then
            [ -L "$exp/$f" ] && [ -L "$got/$f" ] && [ "$(readlink "$exp/$f")" = "$(readlink "$got/$f")" ] ||
                d="symlink differs"
        elif ! cmp -s "$exp/$f" "$got/$f"; then
            d="content differs"
        elif ! same_x "$exp/$f" "$got/$f"; then
            d="executable bit differs"
        fi
        if [ -n "$d" ]; then
            n=$((n + 1))
            if [ -z "$first" ]; then
                first=$f
                why=$d
            fi
        fi
    done < <(LC_ALL=C sort -u "$tmp/exp.list" "$tmp/got.list")
    [ "$n" -eq 0 ] && return 0
    {
        echo "check-vendor: $name is not $CRATE $VERSION + vendor/$CRATE-patches/series"
        echo "  first difference: $name/$first: $why ($n file(s) differ in all)"
        if [ "$why" = "content differs" ]; then
            echo "  diff (expected → $name), first 40 lines:"
            diff -u --label "expected/$first" --label "$name/$first" "$exp/$first" "$got/$first" |
                head -n 40 | sed 's/^/    /'
        fi
        echo "  A deliberate change goes into the series: see scripts/check-vendor.sh --export/--import."
    } >&2
    return 1
}

check() {
    check_series "$SERIES"
    fetch_pristine
    make_base "$tmp/work"
    apply_series "$SERIES" "$tmp/work"
    compare_trees "$tmp/work" "$VENDOR" "vendor/$CRATE" own || exit 1
    echo "check-vendor: vendor/$CRATE = $CRATE $VERSION + $(series_of "$SERIES" | wc -l | tr -d ' ') patches (vendor/$CRATE-patches/series)"
}

GIT_ID=(-c user.name=check-vendor -c user.email=check-vendor@localhost -c commit.gpgsign=false -c core.autocrlf=false)

export_series() {
    local p msg
    if [ -e "$dir" ] && [ -n "$(ls -A "$dir")" ]; then
        die "$dir exists and is not empty"
    fi
    check_series "$SERIES"
    fetch_pristine
    make_base "$dir"
    git -C "$dir" init -q
    git -C "$dir" add -A
    git "${GIT_ID[@]}" -C "$dir" commit -q --no-verify -m "$CRATE $VERSION as published on crates.io" \
        -m "Only ${KEEP[*]} of the package (the base of vendor/$CRATE-patches/series)."
    while read -r p; do
        # The header: everything before the first `diff --git`.
        sed '/^diff --git /,$d' "$PATCHES/$p" >"$tmp/msg"
        [ -s "$tmp/msg" ] || die "$p has no header"
        git -C "$dir" apply --index --whitespace=nowarn "$PATCHES/$p" >"$tmp/apply.log" 2>&1 ||
            die "$p does not apply:
$(cat "$tmp/apply.log")"
        git "${GIT_ID[@]}" -C "$dir" commit -q --no-verify --cleanup=whitespace -F "$tmp/msg"
    done < <(series_of "$SERIES")
    echo "check-vendor: $dir holds $CRATE $VERSION + $(series_of "$SERIES" | wc -l | tr -d ' ') commits"
}

# "Subject: more words" → "subject-more-words" (whole words, at most 52 characters).
slug() {
    tr 'A-Z' 'a-z' | sed -e 's/[^a-z0-9]\{1,\}/-/g' -e 's/^-//' -e 's/-$//' |
        awk '{ n = split($0, w, "-"); s = w[1]; for (i = 2; i <= n && length(s) + 1 + length(w[i]) <= 52; i++) s = s "-" w[i]; print substr(s, 1, 52) }'
}

import_series() {
    local root c n=0 name own
    git -C "$dir" rev-parse --verify -q HEAD >/dev/null || die "$dir is not a git repository with commits"
    [ -z "$(git -C "$dir" status --porcelain)" ] || die "$dir has uncommitted changes"
    [ "$(git -C "$dir" rev-list --max-parents=0 HEAD | wc -l)" -eq 1 ] || die "$dir's history has more than one root"
    [ -z "$(git -C "$dir" rev-list --merges HEAD)" ] || die "$dir's history has merges; make it linear"
    for own in "${OWN[@]}"; do
        [ -z "$(git -C "$dir" ls-files -- "$own")" ] || die "$dir tracks $own, which lives in vendor/$CRATE only"
    done
    root=$(git -C "$dir" rev-list --max-parents=0 HEAD)
    fetch_pristine
    # The root commit must be the published package.
    make_base "$tmp/base"
    mkdir -p "$tmp/root"
    git -C "$dir" archive "$root" | tar -x -C "$tmp/root"
    compare_trees "$tmp/base" "$tmp/root" "$dir (root commit)" || die "$dir's root commit is not $CRATE $VERSION"
    # One patch per later commit: message, blank line, diff.
    mkdir -p "$tmp/patches"
    echo "# Applied in this order to $CRATE $VERSION by scripts/check-vendor.sh (index: vendor/$CRATE/PATCHED.md)." \
        >"$tmp/patches/series"
    while read -r c; do
        n=$((n + 1))
        [ -n "$(git -C "$dir" diff --name-only "$c^" "$c")" ] || die "commit $c changes nothing"
        name=$(printf '%04d-%s.patch' "$n" "$(git -C "$dir" log -1 --format=%s "$c" | slug)")
        {
            git -C "$dir" log -1 --format=%B "$c" | awk 'NF { while (b > 0) { print ""; b-- } print; next } { b++ }'
            echo
            git -C "$dir" -c core.quotepath=off diff --no-color --no-ext-diff --no-textconv --no-renames \
                --src-prefix=a/ --dst-prefix=b/ "$c^" "$c"
        } >"$tmp/patches/$name"
        echo "$name" >>"$tmp/patches/series"
    done < <(git -C "$dir" rev-list --reverse "$root..HEAD")
    # The new series must rebuild DIR's last commit before anything in the repository changes.
    make_base "$tmp/work"
    apply_series "$tmp/patches/series" "$tmp/work"
    mkdir -p "$tmp/head"
    git -C "$dir" archive HEAD | tar -x -C "$tmp/head"
    compare_trees "$tmp/work" "$tmp/head" "$dir (HEAD)" || die "the generated series does not rebuild $dir's HEAD"
    mkdir -p "$PATCHES"
    rm -f "$PATCHES"/*.patch "$SERIES"
    cp "$tmp/patches"/* "$PATCHES/"
    find "$VENDOR" -mindepth 1 -maxdepth 1 $(printf '! -name %s ' "${OWN[@]}") -exec rm -rf {} +
    git -C "$dir" archive HEAD | tar -x -C "$VENDOR"
    echo "check-vendor: wrote $n patches to vendor/$CRATE-patches and vendor/$CRATE from $dir"
    check
}

case $mode in
    check)
        if [ -n "$only" ]; then
            select_crate "$only"
            check
        else
            for c in "${CRATES[@]}"; do
                select_crate "$c"
                rm -rf "${tmp:?}"/*
                check
            done
        fi
        ;;
    export)
        select_crate "${only:-rustdds}"
        export_series
        ;;
    import)
        select_crate "${only:-rustdds}"
        import_series
        ;;
esac
