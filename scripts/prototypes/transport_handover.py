"""Transport hand-over, second approach (issue 25): robot1 takes the hammer with a SIDE grasp.

NOT used by uapa; exploration for the Rust expert, built on `transport_expert.py` (same
folder; its docstring has the first approach and the facts measured there). Run with the
manipulation venv from the repository root:

    T0OFF=0.07 .deps/venv-manip/bin/python scripts/prototypes/transport_handover.py 0,1,2 700

Idea: a grasp's free pivot is the axis of the fingers' contact normal (the pads have
condim 3: no torsional friction). In `transport_expert.py` both arms grasp from above,
fingers closing horizontally, so gravity swings the hammer about that horizontal axis and
it slips out of robot1's hand after the hand-over. Here robot1 approaches horizontally
(gripper pointing towards robot0, ~-y) with its fingers closing VERTICALLY on the handle:
the free pivot is vertical, gravity has no torque about it, and tilting is resisted by the
pads' contact patches. robot0 presents the handle perpendicular to robot1's approach.

Measured on 2026-12-21 (noiseless, horizon 700, seeds 0-9):
- In robot1's side grasp the hammer stays level (handle axis z-component within 0.04 of 0
  while carried) and is dropped into the target bin from z ~1.0: the task completes.
  Successes: T0OFF=0.07 (robot0's grasp 7 cm from the handle centre towards the head):
  seeds 7 (step 435) and 9 (391); T0OFF=0.09: seeds 0 (397), 2 (406), 9 (418). 2-3 of 10.
- robot1's side pose at (0, 0.2, 1.05) is reachable only from a neutral wrist: after the
  trash (whose grasp turns the wrist) the orientation servo falls into a branch with
  joint 6 at its limit (3.75) and the hand climbs to z ~1.38. Going back to the reset
  orientation at the waiting point first, then pitching, ends with joint 5 at its limit
  (+-2.9) and the approach ~9 deg off -y, which is why the approach's yaw is left free
  (`side_target`) and robot0 matches the handle to it. On seed 1 robot1 cannot reach the
  waiting point with the reset orientation at all (stuck at y 0.254 with the wrist
  twisted): the worker's observation has no joint positions, so the expert cannot see
  the limits it runs into; a per-step privileged field (joint positions) would.
- robot0's top grasp across the handle TILTS THE HEAD DOWN while lifting at every grasp
  point tried on seed 2: 0.03, 0.05, 0.07 m from the handle centre (CoM at 0.053, from
  MuJoCo's subtree_com) all end 50-60 deg head-down, 0.09 m (next to the head face at 0.10)
  ~16 deg. The gripper itself stays vertical (its approach axis within 0.1 of -z), so it
  is the hammer turning in the grasp, against what statics about the grasp point predicts;
  not understood. A tilted hammer cannot be side-grasped, so this is what fails most seeds.
- The first prototype closed the fingers when within 1.5 cm of the target height: on the
  hammer that left the pads 1.5 cm above the handle axis (touching its top edge only).
  Here robot0 closes within 6 mm (`ZAT0`).
- Next to try: robot0 holding the hammer as a pendulum (grasp on the tail side, hammer
  hanging head-down, a stable equilibrium) and robot1 taking the vertical handle below it
  with fingers closing horizontally (it then hangs from robot1 too) and dropping it into
  the bin from z >= 1.2; or joint positions in the worker's privileged fields.
Measured on 2026-12-22 (issue 25, `transport_expert.py` with robot1 closing within 6 mm
of the handle like robot0, instead of 1.5 cm): 0 of seeds 0, 1, 7, 9 at horizon 700. The
hammer's geometry from the simulator (payload body frame = handle centre, handle along
local z, half-length 0.10, radius 0.015): head box centred at z +0.1163 (half-sizes 0.0325
x, 0.0163 y and z), subtree centre of mass at z +0.0527, mass 0.049 kg. On seed 0 robot0
grasps at +0.069 along the handle (the head's side of the centre of mass, so statics about
the grasp would lift the head) and the head still goes down while lifting: the handle
axis's z-component runs 0 -> -0.37 -> -0.79 -> -0.89 over a 20 cm lift (steps 175-201),
then the "held" test fails and robot0 lets go. Something other than gravity about the
grasp point turns it (pad contacts off the handle axis, or the fingers' closing motion);
a next attempt should log the contact points of the pads with the handle.
Measured on 2026-12-22 (later; contacts logged with MuJoCo's `data.contact` on seed 0,
steps 100-206): the head-down tilt is the START BIN'S WALL, not the grasp. At rest the
hammer touches only the bin's base; from the first step of robot0's lift (184) the head's
far face (local z +0.132) presses on `transport_start_bin_wall0` (contact normal -y, 3-10 N
growing as the arm rises) and scrapes up it, and the wall's friction holds the head back
while the handle rises: the handle axis's z-component goes 0 -> -0.07 -> -0.61 over
steps 182-204, with both pads on the handle at +0.06..+0.08 throughout. Lifting while
sliding the hammer away from the wall (knob AWAY, metres, during the lift below z 0.97):
seeds 0-9, horizon 700, T0OFF=0.07: AWAY=0 2 of 10 (seeds 7, 9: the earlier result,
reproduced), AWAY=0.03 along -u 4 of 10 (0, 2, 3, 4), AWAY=0.03 AWAY_MODE=centre (towards
the start bin's centre) 4 of 10 (2, 3, 4, 7). Six different seeds succeed in one of the
three. Failures with AWAY=0.03 (along -u), from the state every 50 steps: seed 5,
robot1's trash never reaches the trash bin (robot1 idles at (-0.10, 0.56, 1.02) from step
~100 while robot0 holds the hammer level at the hand-over point from ~325); seed 6, the
trash is in by step 150 and the hammer at the hand-over by 300, but robot1 never leaves
its waiting point (-0.01, 0.26, 1.01) for the side pose (its phase stays unset: the
orientation problem of seed 1 above); seed 8, the hand-over succeeds (robot1 holds it
from ~400) and robot1 stalls with it at (-0.20, 0.40, 1.18), above the target bin's
side, never descending. So after the wall fix the remaining failures are robot1's:
trash, the side pose's reachability, the final drop. Letting go within 6 cm of the bin's
centre instead of 2 (knob DROP_R=0.06, with AWAY=0.03): 4 of 10 again (0, 3, 4, 8: seed 8's
stall is passed, seed 2 now misses; seeds 0 and 3 finish later, 639 and 682, the hammer
landing on a wall first). Over the four variants seven seeds (0, 2, 3, 4, 7, 8, 9) succeed in
at least one and none in all: the outcome is sensitive to small changes; the next step is
a per-seed look at robot1's side of the task (and the privileged joint positions the
earlier note asks for).
Waiting point reached within 8 cm instead of 2 (knob WAIT_TOL=0.08, with AWAY=0.03): 4 of
10 (0, 2, 3, 4). On seed 6 robot1 now leaves the waiting point, takes the hammer (step
~350), carries it to the target bin and lets go at (-0.20, 0.44), but the hammer comes to
rest leaning on the bin's wall (z 0.97, handle axis (0.86, 0.07, -0.5): along x), never
touching the base. (The target bin is square, inner 0.29 x 0.29 m, base at z 0.806, walls
to 0.951, from the model's geoms; the hammer, 0.23 m tail to head face, fits either way.)
That was not it: the hammer on seed 6 rested on robot1's own lower finger, which in the
side grasp stays under the handle when the fingers open. Opening for 10 steps and then
backing the hand out 12 cm along its approach axis (knob RETREAT=1) with WAIT_TOL=0.08
and AWAY=0.03: 6 of 10 (0, 1, 2, 3, 4, 6; steps 426-477), the best so far; seeds 10-19:
4 of 10 (11, 15, 17, 18; steps 395-456), so 10 of 20 in all:

    RETREAT=1 WAIT_TOL=0.08 AWAY=0.03 T0OFF=0.07 .deps/venv-manip/bin/python \
        scripts/prototypes/transport_handover.py 0,1,2,3,4,5,6,7,8,9 700

Sliding only when the head's face is within 2 cm of a start-bin wall (knob AWAY_IF=0.02;
re-tested every lift step until a slide starts), all else as above: 5 of 10 (0, 2, 3, 4, 7):
seed 7 comes back, 1 and 6 are lost; not better than sliding always.
robot1 stalls at its reach short of the bin's centre on seeds 8 and 9 (seed 9: hammer at
(-0.135, 0.374, 1.045), 10 cm from the centre, for 300 steps). Letting go within 10 cm
always (DROP_R=0.10): 5 of 10 (0, 2, 3, 4, 8; 1 and 6 now drop too early). Letting go
within 10 cm only once 20 steps brought the hammer < 3 mm nearer (knob STALL=0.10, DROP_R
default): **7 of 10** (0, 1, 2, 3, 4, 6, 8), the best so far:

    STALL=0.10 RETREAT=1 WAIT_TOL=0.08 AWAY=0.03 T0OFF=0.07 .deps/venv-manip/bin/python \
        scripts/prototypes/transport_handover.py 0,1,2,3,4,5,6,7,8,9 700

Seeds 10-19 with it: 7 of 10 (11, 12, 13, 15, 17, 18, 19; steps 395-622): 14 of 20 in all.
Still failing: 5, 7, 9, 10, 14, 16.
Seeds 20-49 with it (same command, `seq -s, 20 49`): 12 of 30 (20, 21, 22, 24, 26, 27, 31, 34, 41,
43, 45, 46; steps 429-647; ~20 s a success, ~30 s a failure): **26 of 50** over seeds 0-49.
Seeds 10-19 and 20-49 were not used to pick the knobs, so 52 % is the fairer estimate than
the 70 % of seeds 0-9 (where the knobs were tuned). Six failures looked at (state every
25 steps; `... transport_handover.py 23,25,28,29,30,32 700 v 0 0`): three (25, 29, 32) are
robot1 at its reach with the hammer held, 10-12 cm from the target bin's centre at z ~1.09
(hammer at (-0.12..-0.13, 0.33..0.36), bin centre (-0.20, 0.45)) for 200+ steps: STALL=0.10
does not fire at 12 cm; one (23) robot1 never takes the trash (as seed 5); one (28) robot1's
side pose climbs to z 1.31-1.39 and never reaches the pre-grasp (the joint-limit problem of
seeds 1 and 6); one (30) the hammer dropped at (-0.13, 0.48) rests at z 1.00 (on a wall's top
or robot1's finger). robot1's reach over the target bin is the largest single cause.
Knobs added: DROP_R, WAIT_TOL, RETREAT, AWAY_IF, STALL.
Knobs (environment): T0OFF (robot0's grasp offset), ZAT0, LIFT0, TAIL (robot1's grasp, m
towards the tail), HO (hand-over point of the handle centre), ORI_GAIN, PULL, AWAY,
AWAY_MODE.
"""
import math, os, sys, time
import numpy as np
_here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _here); sys.path.insert(0, os.path.join(_here, '..', '..', 'core', 'python'))
from transport_expert import p, turn, yaw, wrap, rot_z_axis, toward, seg, uz_of, HOVER, WALL_CLEAR, CLOSED
import transport_expert as T0

def qmat(q):
    x,y,z,w=q
    return np.array([[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],
                     [2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],
                     [2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]])
def rotvec(R):
    c=max(-1,min(1,(np.trace(R)-1)/2)); th=math.acos(c)
    if th<1e-6: return np.zeros(3)
    v=np.array([R[2,1]-R[1,2],R[0,2]-R[2,0],R[1,0]-R[0,1]])
    n=np.linalg.norm(v)
    if n<1e-9: # ~pi
        w,V=np.linalg.eig(R); ax=np.real(V[:,np.argmin(abs(w-1))]); return th*ax
    return th*v/n
ORI_GAIN=float(os.environ.get("ORI_GAIN","2.0"))
def ori_cmd(q,Rt):
    Rc=qmat(q); e=rotvec(Rt@Rc.T); return [max(-1,min(1,ORI_GAIN*v)) for v in e], float(np.linalg.norm(e))
def side_target(q,sign=None):
    # approach (local z) towards -y, finger axis (local y) vertical; the sign nearer the
    # current pose
    best=None
    for s in ((sign,) if sign else (1,-1)):
        y=np.array([0,0,s*1.0])
        if True:  # the approach's yaw is left free (pure -y is past joint 5's limit)
            z=qmat(q)[:,2].copy(); z[2]=0
            if np.linalg.norm(z)<0.3: z=np.array([0,-1.0,0])
            z/=np.linalg.norm(z)
            # a weak pull towards -y
            z=z+float(os.environ.get('PULL','0.1'))*(np.array([0,-1.0,0])-z); z/=np.linalg.norm(z)
        else: z=np.array([0,-1.0,0])
        x=np.cross(y,z)
        R=np.stack([x,y,z],axis=1)
        ang=np.linalg.norm(rotvec(R@qmat(q).T))
        if best is None or ang<best[0]: best=(ang,R)
    return best[1]

HANDOVER=np.array([float(v) for v in os.environ.get("HO","0,-0.02,1.05").split(",")])
TAIL=float(os.environ.get("TAIL","0.05"))

class Transport(T0.Transport):
    def act(s,o):
        P=o[0:3]; Pq=o[3:7]; T=o[7:10]; Tq=o[10:14]; L=o[14:17]; Lq=o[17:21]
        TB=o[21:24]; XB=o[24:27]; p_in=o[39]>0.5; t_in=o[40]>0.5
        e0=o[41:44]; q0=o[44:48]; g0=o[48]-o[49]
        e1=o[50:53]; q1=o[53:57]; g1=o[57]-o[58]
        u=rot_z_axis(Pq); u[2]=0; u/=np.linalg.norm(u)
        s.u=u
        G0=P+float(os.environ.get("T0OFF","0.07"))*u; G1=P-TAIL*u
        uz=rot_z_axis(Pq)[2]; s.low=P[2]-0.13*abs(uz)-0.02
        hyaw=math.atan2(u[1],u[0])
        lid_home=np.hypot(*(L[:2]-s.start[:2]))<0.28 and L[2]>0.95
        held1 = 0.01<g1<0.037 and seg(e1,P,u)<0.035 and P[2]>0.86
        held0 = 0.01<g0<CLOSED and seg(e0,P,u)<0.05 and P[2]>0.86
        # the hand-over pose: handle along x, whichever end the head is nearer
        if getattr(s,'phase1','wait') in ('side','approach','close','held'):
            az=qmat(q1)[:,2]; ay=math.atan2(az[1],az[0])
            c=[ay+math.pi/2, ay-math.pi/2]
            tyaw=min(c,key=lambda t: abs(wrap(t-hyaw,2*math.pi)))
        else:
            tyaw = 0.0 if abs(wrap(hyaw,2*math.pi))<math.pi/2 else math.pi
        if not hasattr(s,'q1_0'): s.q1_0=q1.copy()
        s.dbg=(held0,held1,round(seg(e1,P,u),3),round(float(np.linalg.norm(e1-G1)),3), getattr(s,'phase1',None))
        a0=s.arm0b(P,G0,hyaw,tyaw,L,Lq,e0,q0,g0,lid_home,held0,held1,p_in)
        a1=s.arm1b(o,P,G1,hyaw,tyaw,T,Tq,TB,XB,e1,q1,g1,t_in,held0,held1,p_in)
        return np.array(a0+a1)
    def arm0b(s,P,G0,hyaw,tyaw,L,Lq,e0,q0,g0,lid_home,held0,held1,p_in):
        if lid_home: return s.lid(L,Lq,e0,q0,g0)
        if getattr(s,'released',False) or p_in or getattr(s,'phase1',None)=='held':
            s.released=True
            if g0<0.06: return [0,0,0,0,0,0,-1.0]
            if e0[2]<1.2: return [0,0,1.0,0,0,0,-1.0]
            goal=np.array([0.0,-0.45,1.2]); return toward(goal-e0,-1.0)
        if held0:
            if s.low<0.97:
                # AWAY: lift while sliding the hammer this far along -u (away from the
                # head's end), so the head does not scrape up the start bin's wall
                away=float(os.environ.get('AWAY','0'))
                # AWAY_IF: slide only when the head's face is within this distance (m) of a
                # wall of the start bin (inner half-width 0.145 about the lid's start)
                if os.environ.get('AWAY_IF') and getattr(s,'lift_from',None) is None:
                    hf=P[:2]+0.132*s.u[:2]; c=s.start[:2]
                    margin=min(0.145-abs(hf[0]-c[0]),0.145-abs(hf[1]-c[1]))
                    if margin>float(os.environ['AWAY_IF']): away=0
                if away>0:
                    if getattr(s,'lift_from',None) is None:
                        # AWAY_MODE=centre: towards the start bin's centre (the lid's start
                        # position) instead of along -u
                        v=-s.u[:2]
                        if os.environ.get('AWAY_MODE')=='centre':
                            v=s.start[:2]-P[:2]; v=v/max(np.linalg.norm(v),1e-6)
                        s.lift_from=P[:2]+away*v
                    d=s.lift_from-P[:2]
                    return [p(d[0]),p(d[1]),0.5,0,0,0,1.0]
                return [0,0,0.5,0,0,0,1.0]
            err=wrap(tyaw-hyaw,2*math.pi)
            if abs(err)>0.2:
                a=[0,0,p(1.10-P[2]),0,0,0,1.0]
                if s.low>1.0: a[5]=turn(err)
                return a
            a=s.carry(e0,P,HANDOVER.copy(),1.0); a[5]=turn(err); return a
        return s.grasp(e0,q0,g0,G0,hyaw,math.pi,lift=float(os.environ.get('LIFT0','0.003')),zat=float(os.environ.get('ZAT0','0.006')))
    def arm1b(s,o,P,G1,hyaw,tyaw,T,Tq,TB,XB,e1,q1,g1,t_in,held0,held1,p_in):
        if not t_in:
            t_held = g1<0.045 and np.linalg.norm(T-e1)<0.03 and T[2]>0.86
            if t_held:
                goal=np.array([XB[0],XB[1],1.0])
                if np.hypot(*(goal[:2]-T[:2]))<0.02: return [0,0,0,0,0,0,-1.0]
                return s.carry(e1,T,goal,1.0)
            return s.grasp(e1,q1,g1,T,yaw(Tq),math.pi/2,closed_thr=0.045,lift=0.005)
        ph=getattr(s,'phase1','wait')
        if ph=='wait':
            W=HANDOVER+np.array([0,0.22,0.0])
            rot,rerr=ori_cmd(q1,qmat(s.q1_0))
            a=toward(W-e1,-1.0); a[3:6]=rot
            # WAIT_TOL: how near the waiting point counts as there (m); on some seeds the
            # reset orientation cannot reach it (seeds 1, 6)
            if rerr<0.15 and np.linalg.norm(W-e1)<float(os.environ.get('WAIT_TOL','0.02')): s.phase1='side'
            return a
        if not hasattr(s,'sign1'):
            Rt=side_target(q1); s.sign1=1 if Rt[2,1]>0 else -1
        Rt=side_target(q1,s.sign1); rot,rerr=ori_cmd(q1,Rt)
        az=qmat(q1)[:,2]; az[2]=0; az/=np.linalg.norm(az)
        if p_in:
            s.phase1='done'; return [0,0.5,0.5,0,0,0,-1.0]
        if ph in ('side','approach'):
            ready = held0 and np.linalg.norm(P-HANDOVER)<0.03 and abs(wrap(tyaw-hyaw,2*math.pi))<0.1
            pre=G1-0.10*az
            if not ready or rerr>0.1 or ph=='side':
                goal = pre if ready else HANDOVER+np.array([0,0.22,0.0])
                a=toward(goal-e1,-1.0); a[3:6]=rot
                if ready and rerr<0.1 and np.linalg.norm(pre-e1)<0.02: s.phase1='approach'
                return a
            # slide in along -y at the handle's height
            d=G1-e1
            if np.linalg.norm(d)<0.012:
                s.phase1='close'
            a=toward(d,-1.0); a[3:6]=rot; return a
        if ph=='close':
            a=[*[p(v) for v in (G1-e1)],*rot,1.0]
            s.nclose=getattr(s,'nclose',0)+1 if g1<0.045 else 0
            if s.nclose>=12 and seg(e1,P,s.u)<0.035: s.phase1='held'
            return a
        if ph=='held':
            if not getattr(s,'released',False) or g0_closed(o):
                return [0,0,0,*rot,1.0]
            # carry: keep the hammer above the walls until over the target bin, then let go
            goal=np.array([TB[0],TB[1],1.0]); d=goal-P
            lowest=P[2]-0.13*abs(uz_of(o))-0.02
            # DROP_R: let go within this xy distance of the bin's centre (m); STALL (m): also
            # let go within it when the last 20 steps brought the hammer < 3 mm nearer
            # (robot1 at its reach, seeds 8, 9)
            dist=float(np.hypot(d[0],d[1]))
            s.hist=(getattr(s,'hist',[])+[dist])[-21:]
            stalled=len(s.hist)==21 and s.hist[0]-dist<0.003 and lowest>=1.0
            if dist<float(os.environ.get('DROP_R','0.02')) or (stalled and dist<float(os.environ.get('STALL','0'))):
                s.phase1='drop'; return [0,0,0,*rot,-1.0]
            if lowest<1.0: a=[0,0,1.0,*rot,1.0]; return a
            return [p(d[0]),p(d[1]),p(d[2]),*rot,1.0]
        if ph=='drop':
            # RETREAT=1: open for 10 steps, then back the hand out along its approach axis:
            # in the side grasp the lower finger stays under the handle when the fingers
            # open, and the hammer rests on it (seed 6)
            s.ndrop=getattr(s,'ndrop',0)+1
            if os.environ.get('RETREAT')=='1' and s.ndrop>10:
                if not hasattr(s,'back'): s.back=e1-0.12*az
                a=toward(s.back-e1,-1.0); return a
            return [0,0,0,0,0,0,-1.0]
        return [0]*7
def g0_closed(o): return (o[48]-o[49])<0.06

def main():
    import env_worker as w
    e=w.make("transport",700); e.spec()
    o=e.reset(0); start=o[14:17].copy()
    seeds=[int(x) for x in sys.argv[1].split(",")]; H=int(sys.argv[2])
    verbose=len(sys.argv)>3
    res=[]
    for sd in seeds:
        o=e.reset(sd); x=Transport(start); t0=time.time(); ok=None
        for k in range(H):
            a=x.act(o); o,r,_,done=e.step(a)
            if verbose and (k%25==0 or (int(sys.argv[4])<=k<int(sys.argv[5]) and k%3==0)):
                print(k,"P",np.round(o[0:3],3),"e0",np.round(o[41:44],3),"g0",round(o[48]-o[49],3),"e1",np.round(o[50:53],3),"g1",round(o[57]-o[58],3),"fl",o[39],o[40],"u",np.round(rot_z_axis(o[3:7]),2),x.dbg, flush=True)
            if done: ok=k; break
        print("seed",sd,"success at",ok,"time",round(time.time()-t0,1),flush=True); res.append(ok)
    print("ok",sum(r is not None for r in res),"of",len(res))
if __name__=='__main__': main()
