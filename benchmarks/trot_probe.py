import sys; sys.path.insert(0,'/work/main')
import wbc, numpy as np, time, pinocchio as pin
from wbc.quadruped_control import LocomotionController, LocomotionGains
from wbc.plants import MujocoPlant
name=sys.argv[1]; vx=float(sys.argv[2]); T=float(sys.argv[3]); gait=sys.argv[4]
kw=eval(sys.argv[5]) if len(sys.argv)>5 else {}
gk=eval(sys.argv[6]) if len(sys.argv)>6 else {}
r=wbc.load_robot(name); plant=MujocoPlant(r)
ctl=LocomotionController(r, gait=gait, gains=LocomotionGains(**gk), **kw)
q=r.standing_configuration(); plant.reset(q)
ctl.set_command(vx,0,0)
st={'failed':0,'degraded':0,'solved':0}; log=[]
for k in range(int(T/1e-3)):
    q,v=plant.state(); t=k*1e-3
    cf=plant.foot_in_contact(); contact=[cf[f] for f in r.profile.feet]
    out=ctl.compute(t,q,v,contact); st[out.status]+=1
    if out.status=="failed" and (st["failed"]<4 or st["failed"]%50==0): print("fail",t,out.message)
    plant.step(out.tau)
    rpy=pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())
    if k%100==0: log.append((round(t,2), round(q[0],3), round(q[2],3), np.round(rpy,2).tolist(), round(np.abs(out.tau).max()/r.tau_limit[0],2), contact))
    if q[2]<0.5*ctl.base_height: print('FELL at', t); break
for l in log: print(l)
print(st, 'period', ctl.scheduler.schedule.period, 'x', q[0])
