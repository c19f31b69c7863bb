#!/usr/bin/env python3
"""Makes the radio-format test inputs at test time from the bundled FITS cube (nothing large is
committed). Needs numpy, astropy, and for each kind python3-casacore or python3-h5py.

  radio_inputs.py fits    SRC.fits OUTDIR   OUTDIR/cube.fits (FREQ axis, beam, RESTFRQ, blanks) and
                                            OUTDIR/stokes.fits (RA, Dec, STOKES, FREQ: I Q U V)
  radio_inputs.py casa    OUTDIR            OUTDIR/cube.image (+ a mask), cube_export.fits (its FITS
                                            export), stokes.image, stokes_export.fits
  radio_inputs.py hdf5    OUTDIR            OUTDIR/cube.h5 and stokes.h5 in CARTA's IDIA schema
Exit status 3: a module is missing (the test skips, saying which).
"""
import os
import sys


def need(module):
    try:
        return __import__(module, fromlist=["*"])
    except ImportError as e:
        print(f"missing python module {module}: {e}", file=sys.stderr)
        sys.exit(3)


def make_fits(src, out):
    np = need("numpy")
    fits = need("astropy.io.fits")
    data = fits.getdata(src).astype(np.float32)  # (nz, ny, nx)
    nz, ny, nx = data.shape
    data[:, 0:6, 0:9] = np.nan  # a blank corner
    h = fits.Header()
    h["BUNIT"] = "Jy/beam"
    h["BMAJ"] = 1.25e-2
    h["BMIN"] = 1.0e-2
    h["BPA"] = 35.0
    h["BTYPE"] = "Intensity"
    h["OBJECT"] = "L1448"
    h["EQUINOX"] = 2000.0
    h["RADESYS"] = "FK5"
    h["CTYPE1"], h["CRVAL1"], h["CDELT1"], h["CRPIX1"], h["CUNIT1"] = "RA---SIN", 51.4, -2.5e-3, 53.0, "deg"
    h["CTYPE2"], h["CRVAL2"], h["CDELT2"], h["CRPIX2"], h["CUNIT2"] = "DEC--SIN", 30.75, 2.5e-3, 52.0, "deg"
    spectral = ("FREQ", 110.2013541e9, -24414.0625, 27.0, "Hz")
    h["RESTFRQ"] = 110.2013541e9
    h["SPECSYS"] = "LSRK"
    cube = h.copy()
    cube["CTYPE3"], cube["CRVAL3"], cube["CDELT3"], cube["CRPIX3"], cube["CUNIT3"] = spectral
    fits.PrimaryHDU(data, cube).writeto(os.path.join(out, "cube.fits"), overwrite=True)
    # Four Stokes planes in the order tclean writes (RA, Dec, Stokes, frequency), each different.
    planes = [data, 0.5 * data - 0.01, -0.25 * data + 0.02, 0.125 * data]
    st = np.stack(planes, axis=1)  # (nz, 4, ny, nx): FITS axis 3 = STOKES, 4 = FREQ
    sh = h.copy()
    sh["CTYPE3"], sh["CRVAL3"], sh["CDELT3"], sh["CRPIX3"] = "STOKES", 1.0, 1.0, 1.0
    sh["CTYPE4"], sh["CRVAL4"], sh["CDELT4"], sh["CRPIX4"], sh["CUNIT4"] = spectral
    fits.PrimaryHDU(st.astype(np.float32), sh).writeto(os.path.join(out, "stokes.fits"), overwrite=True)


def make_casa(out):
    np = need("numpy")
    ci = need("casacore.images")
    for name in ("cube", "stokes"):
        im = ci.image(os.path.join(out, name + ".fits"))
        im.saveas(os.path.join(out, name + ".image"), overwrite=True)
        del im
        im = ci.image(os.path.join(out, name + ".image"))
        if name == "cube":
            # A mask on finite pixels (numpy convention: True = bad), beside the NaN blanks.
            m = im.getmask()
            m[10:14, 40:50, 30:60] = True
            im.putmask(m)
        # Frequency axes, as CASA's exportfits writes by default (python-casacore's tofits keeps
        # the Stokes axis where it is; skybrick's header moves it last, as exportfits does).
        im.tofits(os.path.join(out, name + "_export.fits"), overwrite=True, velocity=False, optical=False)
        del im


def write_idia(np, h5py, path, hdr, data):
    with h5py.File(path, "w") as f:
        g = f.create_group("0")
        g.attrs["SCHEMA_VERSION"] = "0.3"
        g.attrs["HDF5_CONVERTER"] = "fits2idia"
        g.attrs["HDF5_CONVERTER_VERSION"] = "0.5.0"
        for card in hdr.cards:
            key = card.keyword
            if not key or key in ("COMMENT", "HISTORY") or key in g.attrs:
                continue
            v = card.value
            if isinstance(v, bool):
                g.attrs[key] = np.bool_(v)
            elif isinstance(v, int):
                g.attrs[key] = np.int64(v)
            elif isinstance(v, float):
                g.attrs[key] = np.float64(v)
            else:
                g.attrs.create(key, np.bytes_(str(v)))  # fits2idia writes fixed-length strings
        chunks = (1,) * (data.ndim - 2) + (min(512, data.shape[-2]), min(512, data.shape[-1]))
        g.create_dataset("DATA", data=data, chunks=chunks)


def make_hdf5(out):
    """CARTA's IDIA schema as fits2idia writes it: group "0" holding dataset "DATA" (float32, the
    FITS axes reversed: [stokes,] depth, height, width) and one attribute per FITS header card
    (strings, booleans, doubles, integers; COMMENT and HISTORY left out), plus SCHEMA_VERSION,
    HDF5_CONVERTER and HDF5_CONVERTER_VERSION."""
    np = need("numpy")
    fits = need("astropy.io.fits")
    h5py = need("h5py")
    for name in ("cube", "stokes"):
        with fits.open(os.path.join(out, name + ".fits")) as hdul:
            hdr = hdul[0].header
            data = hdul[0].data.astype("<f4")
        write_idia(np, h5py, os.path.join(out, name + ".h5"), hdr, data)
        if name == "cube":
            # The same values as float64: read through double, still bit-exact.
            write_idia(np, h5py, os.path.join(out, "cube64.hdf5"), hdr, data.astype("<f8"))
    # Attributes a FITS header cannot hold as they are: bytes beyond ASCII, a NaN, a long key.
    write_idia(np, h5py, os.path.join(out, "odd.h5"), fits.getheader(os.path.join(out, "cube.fits")),
               fits.getdata(os.path.join(out, "cube.fits")).astype("<f4"))
    with h5py.File(os.path.join(out, "odd.h5"), "a") as f:
        g = f["0"]
        del g.attrs["OBJECT"]
        g.attrs.create("OBJECT", np.bytes_(b"caf\xe9 \x01L1448"))
        g.attrs["DATAMIN"] = np.float64("nan")
        g.attrs["LONGKEYNAME"] = np.float64(1.5)
    with h5py.File(os.path.join(out, "nogroup.h5"), "w") as f:
        f.create_group("other").create_dataset("DATA", data=np.zeros((2, 2, 2), "<f4"))


def main():
    kind = sys.argv[1]
    if kind == "fits":
        make_fits(sys.argv[2], sys.argv[3])
    elif kind == "casa":
        make_casa(sys.argv[2])
    elif kind == "hdf5":
        make_hdf5(sys.argv[2])
    else:
        sys.exit(f"unknown kind {kind}")


if __name__ == "__main__":
    main()
