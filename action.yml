name: skydesign certify
description: >-
  Certify sky-highway networks (GraphML) with skydesign: GitHub annotations, a job summary per file,
  SARIF for code scanning and the HTML reports as an artifact.
branding:
  icon: check-circle
  color: blue

inputs:
  paths:
    description: >-
      Networks to certify: paths, folders (every *.graphml below) or globs (** for any depth), separated by
      spaces or new lines (quote a path that holds a space). Empty: the GraphML files the pull request adds or
      changes (outside a pull request: every tracked *.graphml).
    default: ""
  method:
    description: paper, exact or both (the exact check decides, the paper's conditions are reported beside it).
    default: both
  args:
    description: Further options of skydesign certify, e.g. "--r-a 3 --r-aw 9" or "--config sky.toml".
    default: ""
  skydesign:
    description: What pip installs, e.g. "skydesign==0.1.0"; empty = this action's own checkout.
    default: ""
  python-version:
    description: Python set up by actions/setup-python; empty = the runner's python.
    default: "3.11"
  sarif:
    description: The SARIF 2.1.0 file written (one result per violation).
    default: skydesign.sarif
  upload-sarif:
    description: "true: upload the SARIF file to GitHub code scanning (needs permissions: security-events: write)."
    default: "false"
  reports-artifact:
    description: Name of the artifact holding the HTML reports; empty = no upload.
    default: skydesign-reports
  fail-on-violation:
    description: "true: the step fails when a network is not certified (unreadable input and internal errors always fail it)."
    default: "true"

outputs:
  exit-code:
    description: skydesign certify's exit code, the worst over the files (0 certified, 1 not, 2 bad input, 3 internal).
    value: ${{ steps.certify.outputs.exit-code }}
  files:
    description: How many networks were certified.
    value: ${{ steps.files.outputs.count }}
  sarif:
    description: Path of the SARIF file.
    value: ${{ steps.certify.outputs.sarif }}
  reports:
    description: Folder of the HTML reports.
    value: ${{ steps.certify.outputs.reports }}

runs:
  using: composite
  steps:
    - name: Set up Python
      if: inputs.python-version != ''
      uses: actions/setup-python@v5
      with:
        python-version: ${{ inputs.python-version }}

    - name: Install skydesign
      id: install
      shell: bash
      env:
        SPEC: ${{ inputs.skydesign }}
        ACTION_PATH: ${{ github.action_path }}
      run: python -m pip install --disable-pip-version-check --quiet "${SPEC:-$ACTION_PATH}"

    - name: Select the networks
      id: files
      shell: python
      env:
        PATHS: ${{ inputs.paths }}
        BASE_SHA: ${{ github.event.pull_request.base.sha }}
      run: |
        import glob, os, shlex, subprocess

        def git(*args):
            return subprocess.run(["git", *args], capture_output=True, text=True)

        def changed(base, head="HEAD"):
            # HEAD is the checked-out commit: on a pull request actions/checkout's merge commit, whose diff
            # from the base is the pull request's change even in a shallow clone
            if git("cat-file", "-e", base + "^{commit}").returncode:
                git("fetch", "--no-tags", "--depth=1", "origin", base)
            merge_base = git("merge-base", base, head)
            ends = [merge_base.stdout.strip() if merge_base.returncode == 0 else base, head]
            out = git("diff", "--name-only", "--diff-filter=d", "-z", *ends, "--", "*.graphml", "*.GraphML")
            if out.returncode:
                raise SystemExit(f"::error title=skydesign certify::git diff {' '.join(ends)} failed: {out.stderr.strip()}")
            return [p for p in out.stdout.split("\0") if p]

        files = []
        patterns = shlex.split(os.environ.get("PATHS", ""))
        for pattern in patterns:
            if os.path.isdir(pattern):
                pattern = os.path.join(pattern, "**", "*.graphml")
            matches = sorted(glob.glob(pattern, recursive=True)) if glob.has_magic(pattern) else [pattern]
            if not matches:
                print(f"::warning title=skydesign certify::{pattern} matches no file")
            files += matches
        if not patterns:
            base = os.environ.get("BASE_SHA", "")
            files = changed(base) if base else git("ls-files", "-z", "--", "*.graphml", "*.GraphML").stdout.split("\0")
        files = list(dict.fromkeys(f for f in files if f))
        listing = os.path.join(os.environ.get("RUNNER_TEMP", "."), "skydesign-files.txt")
        with open(listing, "w", encoding="utf-8") as out:
            out.write("".join(f + "\n" for f in files))
        with open(os.environ["GITHUB_OUTPUT"], "a", encoding="utf-8") as out:
            out.write(f"list={listing}\ncount={len(files)}\n")
        print(f"skydesign certify: {len(files)} network(s): " + ", ".join(files))

    - name: Certify
      id: certify
      shell: bash
      env:
        LIST: ${{ steps.files.outputs.list }}
        METHOD: ${{ inputs.method }}
        ARGS: ${{ inputs.args }}
        SARIF: ${{ inputs.sarif }}
      run: |
        reports="${RUNNER_TEMP:-.}/skydesign-reports"
        mapfile -t files < "$LIST"
        if [ "${#files[@]}" -eq 0 ]; then
          echo "## skydesign certify: no GraphML network to certify" >> "$GITHUB_STEP_SUMMARY"
          echo "exit-code=0" >> "$GITHUB_OUTPUT"
          exit 0
        fi
        set +e
        # shellcheck disable=SC2086  # ARGS holds several options
        skydesign certify "${files[@]}" --method "$METHOD" --format github --sarif "$SARIF" \
          --report-dir "$reports" --step-summary "$GITHUB_STEP_SUMMARY" --quiet $ARGS
        code=$?
        {
          echo "exit-code=$code"
          echo "sarif=$SARIF"
          echo "reports=$reports"
        } >> "$GITHUB_OUTPUT"

    - name: Upload the HTML reports
      if: always() && inputs.reports-artifact != '' && steps.certify.outputs.reports != ''
      uses: actions/upload-artifact@v4
      with:
        name: ${{ inputs.reports-artifact }}
        path: ${{ steps.certify.outputs.reports }}
        if-no-files-found: ignore

    - name: Upload SARIF to code scanning
      if: always() && inputs.upload-sarif == 'true' && steps.certify.outputs.sarif != ''
      uses: github/codeql-action/upload-sarif@v3
      with:
        sarif_file: ${{ steps.certify.outputs.sarif }}
        category: skydesign

    - name: Verdict
      shell: bash
      env:
        CODE: ${{ steps.certify.outputs.exit-code }}
        FAIL: ${{ inputs.fail-on-violation }}
      run: |
        if [ "${CODE:-3}" -ge 2 ] || { [ "$CODE" -eq 1 ] && [ "$FAIL" = "true" ]; }; then
          echo "::error title=skydesign certify::exit code $CODE (1 = a network is not certified, 2 = bad input, 3 = internal error)"
          exit "$CODE"
        fi
