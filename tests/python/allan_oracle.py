#!/usr/bin/env python3
"""The overlapping Allan deviation of an IMU CSV by an independent implementation, PyPI
`allantools` (`oadev` of frequency data), at the averaging times of a kestrel curve, for the
Rust end-to-end tests to compare with `kestrel calibrate --noise --curve`.

  allan_oracle.py DATA.csv CURVE.csv
      DATA.csv: `t_s,gx,gy,gz,ax,ay,az` (a header line is skipped). The rate is taken as
      kestrel documents it: (n - 1) / (t_last - t_first), the mean of the stamps.
      CURVE.csv: kestrel's curve; only its `tau_s` column is used.
      Prints one JSON object: {"rate_hz", "taus", "adev": [6 lists], "n": [6 lists]}.
"""

import json
import sys

import allantools
import numpy as np


def main():
    data_path, curve_path = sys.argv[1], sys.argv[2]
    data = np.genfromtxt(data_path, delimiter=",", skip_header=1)
    curve = np.genfromtxt(curve_path, delimiter=",", skip_header=1, ndmin=2)
    t = data[:, 0]
    rate = (len(t) - 1) / (t[-1] - t[0])
    taus = curve[:, 0]
    out = {"rate_hz": rate, "taus": [], "adev": [], "n": []}
    for column in range(1, 7):
        taus_used, dev, _err, ns = allantools.oadev(data[:, column], rate=rate, data_type="freq", taus=taus)
        out["taus"] = [float(x) for x in taus_used]
        out["adev"].append([float(x) for x in dev])
        out["n"].append([int(x) for x in ns])
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
