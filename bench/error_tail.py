# error_tail.py IMAGE.exr REFERENCE.exr: where a relative RMS error sits
# (issue 36, grandcentral).  Prints the error (as lumatrix compare), the
# error with the reference's brightest 0.1 / 1 % pixels left out, with the
# pixels of largest error left out, the share of the squared error in the
# top 0.1 / 1 / 10 % error pixels, the reference's squared norm in its
# brightest pixels, the ratio of the images' sums and the five worst pixels
# (x, y, |error|, |reference|).  Uncompressed EXR only (--compression none);
# plain Python, no numpy.
import struct, sys, math
def read_exr(path):
    d = open(path,'rb').read()
    assert struct.unpack_from('<I', d, 0)[0] == 20000630
    p = 8; attrs = {}
    while d[p] != 0:
        e = d.index(b'\0', p); name = d[p:e].decode(); p = e+1
        e = d.index(b'\0', p); typ = d[p:e].decode(); p = e+1
        sz = struct.unpack_from('<i', d, p)[0]; p += 4
        attrs[name] = (typ, d[p:p+sz]); p += sz
    p += 1
    # channels
    ch = []; cd = attrs['channels'][1]; q = 0
    while cd[q] != 0:
        e = cd.index(b'\0', q); n = cd[q:e].decode(); q = e+1
        pt = struct.unpack_from('<i', cd, q)[0]; q += 16
        ch.append((n, pt))
    assert attrs['compression'][1][0] == 0, 'need uncompressed'
    x0,y0,x1,y1 = struct.unpack('<4i', attrs['dataWindow'][1])
    W, H = x1-x0+1, y1-y0+1
    p += 8*H
    img = {n: [None]*H for n,_ in ch}
    for _ in range(H):
        y, sz = struct.unpack_from('<ii', d, p); p += 8; q = p
        for n, pt in ch:
            if pt == 2:
                img[n][y-y0] = struct.unpack_from('<%df'%W, d, q); q += 4*W
            else:
                img[n][y-y0] = struct.unpack_from('<%de'%W, d, q); q += 2*W
        p += sz
    return W, H, [(img['R'][y][x], img['G'][y][x], img['B'][y][x]) for y in range(H) for x in range(W)]
def stats(a, r, W, H, tag=''):
    se = [sum((a[i][c]-r[i][c])**2 for c in range(3)) for i in range(len(r))]
    rn = [sum(r[i][c]**2 for c in range(3)) for i in range(len(r))]
    tot = math.sqrt(sum(se)/sum(rn))
    n = len(r)
    out = {'err': tot}
    # exclude brightest reference pixels
    order = sorted(range(n), key=lambda i: -rn[i])
    for frac in (0.001, 0.01):
        k = max(1, int(round(frac*n))); ex = set(order[:k])
        out['excl_ref_top%g' % (frac*100)] = math.sqrt(sum(se[i] for i in range(n) if i not in ex)/sum(rn[i] for i in range(n) if i not in ex))
    # exclude the pixels with largest squared error
    eo = sorted(range(n), key=lambda i: -se[i])
    for frac in (0.001, 0.01):
        k = max(1, int(round(frac*n))); ex = set(eo[:k])
        out['excl_err_top%g' % (frac*100)] = math.sqrt(sum(se[i] for i in range(n) if i not in ex)/sum(rn[i] for i in range(n) if i not in ex))
    # share of the squared error in the top pixels
    S = sum(se)
    for frac in (0.001, 0.01, 0.1):
        k = max(1, int(round(frac*n)))
        out['share_err_top%g' % (frac*100)] = sum(se[i] for i in eo[:k])/S
    # share of reference energy in top pixels
    R = sum(rn)
    for frac in (0.001, 0.01):
        k = max(1, int(round(frac*n)))
        out['share_refnorm_top%g' % (frac*100)] = sum(rn[i] for i in order[:k])/R
    # bias: ratio of sums
    out['mean_ratio'] = sum(sum(a[i]) for i in range(n))/sum(sum(r[i]) for i in range(n))
    # where: top error pixels coordinates
    out['top_err_px'] = [(i%W, i//W, round(math.sqrt(se[i]),2), round(math.sqrt(rn[i]),2)) for i in eo[:5]]
    return out
if __name__ == '__main__':
    W,H,a = read_exr(sys.argv[1]); W2,H2,r = read_exr(sys.argv[2])
    s = stats(a, r, W, H)
    for k,v in s.items(): print(k, v if not isinstance(v,float) else '%.4f'%v)
