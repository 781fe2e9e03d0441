# error_png.py OUT.png REF.exr A.exr [B.exr ...]: panels side by side:
# the reference (tone-mapped, log), then |X - REF| per pixel (log scale,
# the same scale for all), and a last panel marking the top 0.1 % error pixels of A in red.
import sys, math, zlib, struct
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__))); from error_tail import read_exr
out, refp, others = sys.argv[1], sys.argv[2], sys.argv[3:]
W, H, r = read_exr(refp)
imgs = [read_exr(p)[2] for p in others]
def lum(c): return 0.2126*c[0]+0.7152*c[1]+0.0722*c[2]
lo, hi = 1e-2, 2e2
def logmap(v):
    v = max(v, lo); return min(1.0, math.log(v/lo)/math.log(hi/lo))
panels = []
panels.append([[int(255*logmap(lum(r[y*W+x])))]*3 for y in range(H) for x in range(W)])
for a in imgs:
    panels.append([[int(255*logmap(math.sqrt(sum((a[i][c]-r[i][c])**2 for c in range(3)))))]*3 for i in range(W*H)])
a = imgs[0]
se = [sum((a[i][c]-r[i][c])**2 for c in range(3)) for i in range(W*H)]
top = set(sorted(range(W*H), key=lambda i: -se[i])[:max(1, W*H//1000)])
panels.append([[255,0,0] if i in top else [int(80*logmap(lum(r[i])))]*3 for i in range(W*H)])
gap = 4; TW = len(panels)*2*W + (len(panels)-1)*gap
rows = []
for y in range(H):
    row = bytearray([0])
    for k, pnl in enumerate(panels):
        for x in range(W): row += bytes(pnl[y*W+x])*2
        if k < len(panels)-1: row += bytes([255,255,255]*gap)
    rows.append(bytes(row)); rows.append(bytes(row))
def chunk(t, d): return struct.pack('>I', len(d)) + t + d + struct.pack('>I', zlib.crc32(t+d) & 0xffffffff)
png = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', TW, 2*H, 8, 2, 0, 0, 0)) + chunk(b'IDAT', zlib.compress(b''.join(rows), 9)) + chunk(b'IEND', b'')
open(out, 'wb').write(png)
